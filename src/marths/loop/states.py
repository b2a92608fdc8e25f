"""The executive's vocabulary: the run's states, the interlocks' actions and the codes of the kernel interlocks.

A leaf of :mod:`marths.loop`: the policy, the kernels and the executive all speak it (:mod:`marths.loop.executive`
re-exports every name).
"""

# states
IDLE, ARMED, RAMP_IN, RUNNING, HOLDING, RAMP_OUT, FINISHED, ABORTED = range(8)
STATE_NAMES = ("idle", "armed", "ramp-in", "running", "holding", "ramp-out", "finished", "aborted")
# actions
CONTINUE, HOLD, ABORT = 0, 1, 2
ACTIONS = {"continue": CONTINUE, "hold": HOLD, "abort": ABORT}
ACTION_NAMES = {v: k for k, v in ACTIONS.items()}
# interlocks checked by the kernel (codes), in the order they are reported
VELOCITY, FORCE, TRACKING, STUCK = 1, 2, 3, 4
KERNEL_INTERLOCKS = {VELOCITY: "velocity", FORCE: "force", TRACKING: "tracking-error", STUCK: "stuck-sensor"}
