# The env options each id trains with by default (`python -m agents.train`; `--env-kwargs`
# items replace them key by key; rl-zoo3 takes them as `--env-kwargs`): those of the shipped
# agents (agents/reference/agent.json, agents/teleop/*/agent.json). A one-port agent decides
# every 10 servo ticks (5 ms) on the last 4 frames: deciding every tick, the learning page
# shows, it does not learn. The teleoperation ids decide every 10 samples by default.
HapticGym/Randomized-v0: &one-port {action_repeat: 10, history: 4}
HapticGym/WallContact-v0: *one-port
HapticGym/ActiveWall-v0: *one-port
HapticGym/Resetting-v0: *one-port
HapticGym/ActiveDisplay-v0: *one-port
HapticGym/Randomized-v1: *one-port
HapticGym/Teleop-Randomized-v0: {}
HapticGym/Teleop-WallContact-v0: {}
HapticGym/Teleop-Randomized-v1: {}
HapticGym/Teleop-WallContact-v1: {}
