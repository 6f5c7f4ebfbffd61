"""The plants as Gymnasium environments (issue 22): `unimoto.gym` registers them.

env.py: `UnimotoEnv`, one scenario's control steps driven by a given action, through the
loop's own stages (harness/loop.py `_Loop.sense` and `_Loop.act`); spaces.py: the action's
bounds and the observation's layouts; reward.py: the eq. 7.15 reward.
"""
