"""``python -m haptic_gym.score`` (:mod:`haptic_gym.score.cli`)."""

import sys

from haptic_gym.score.cli import main

sys.exit(main())
