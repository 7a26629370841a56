"""sb3-contrib's recurrent actor-critic policy (RecurrentPPO's ``MlpLstmPolicy``) with its
training pass computed in one LSTM call per padded sequence.

RecurrentPPO trains on minibatches of sequences that its rollout buffer cuts at every episode
start, at every change of env and at the minibatch's first row
(``sb3_contrib.common.recurrent.buffers.create_sequencers``), and pads to one length. Its
policy's ``_process_sequence`` then steps the LSTM one time step at a time in a Python loop
whenever any row of the minibatch begins an episode, which is almost always: an LSTM call per
time step of the longest sequence, for the actor and for the critic, forward and backward.
On this task that loop is nine tenths of a training run's wall time (the training-bench block
on docs/learning.md).

Because a sequence is cut at every episode start, an episode can start only at a sequence's
first step. Resetting the state there, ``(1 - episode_start) * state``, and then running the
LSTM over the whole padded sequence in one call computes the same function as the loop: the
same outputs (bit for bit on CPU in ``tests/test_recurrent_policy.py``) and the same gradients
(to float32 rounding: the fused backward sums over time in another order). A batch in which an
episode starts later than a sequence's first step (a caller other than RecurrentPPO's buffer)
falls back to the loop. Nothing else differs from sb3-contrib's policy: RecurrentPPO with this
policy is RecurrentPPO.

Importing this module imports sb3-contrib (the ``train`` extra). A model saved with this policy
records this module as its policy's, so loading it imports this module again.
"""

from __future__ import annotations

import torch as th
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from torch import nn

__all__ = ["WholeSequenceMlpLstmPolicy"]


class WholeSequenceMlpLstmPolicy(RecurrentActorCriticPolicy):
    """RecurrentPPO's ``MlpLstmPolicy``; each padded sequence through the LSTM in one call.
    A hyperparameter file names it by its class name (``policy: WholeSequenceMlpLstmPolicy``
    in ``agents/hyperparams/ppo_lstm.yml``; :func:`agents.train.build_model` resolves it)."""

    @staticmethod
    def _process_sequence(
        features: th.Tensor,
        lstm_states: tuple[th.Tensor, th.Tensor],
        episode_starts: th.Tensor,
        lstm: nn.LSTM,
    ) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        """The LSTM's outputs over ``features`` and its final states, as
        ``RecurrentActorCriticPolicy._process_sequence`` gives them.

        Args:
            features: ``(n_seq * length, input_size)``, sequence after sequence.
            lstm_states: hidden and cell states before each sequence,
                ``(num_layers, n_seq, hidden_size)`` each.
            episode_starts: ``(n_seq * length,)``, 1.0 where an episode starts (its state
                reset to zero there).
            lstm: the actor's or the critic's LSTM.
        """
        n_seq = lstm_states[0].shape[1]
        sequences = features.reshape((n_seq, -1, lstm.input_size)).swapaxes(0, 1)
        starts = episode_starts.reshape((n_seq, -1)).swapaxes(0, 1)
        if bool(th.any(starts[1:] != 0.0)):  # an episode starts inside a sequence: the loop
            return RecurrentActorCriticPolicy._process_sequence(features, lstm_states,
                                                                episode_starts, lstm)
        keep = (1.0 - starts[0]).view(1, n_seq, 1)
        outputs, states = lstm(sequences, (keep * lstm_states[0], keep * lstm_states[1]))
        return th.flatten(outputs.transpose(0, 1), start_dim=0, end_dim=1), states
