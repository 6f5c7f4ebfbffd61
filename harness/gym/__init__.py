"""The plants as Gymnasium environments (issue 22): `unimoto.gym` registers them.

env.py: `UnimotoEnv`, one scenario's control steps driven by a given action; kernels.py:
the two pipeline calls of a step (harness/pipeline/step.py's `actuate` and `sense`);
spaces.py: the action's bounds and the observation's layouts; reward.py: the eq. 7.15
reward.
"""
