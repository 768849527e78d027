"""stable-baselines3 behind a ``LearnedShield``: the agent learns from the action the shield took (docs/shield.md).

Without it, stable-baselines3 stores a replaced step as the forward move the agent asked for, which earned a
turn's reward and a turned view: the agent learns what its forward move did not do.
"""

import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import obs_as_tensor


class LearnFromShieldActions(BaseCallback):
    """Where the shield replaced an action (``info["shield_intervened"]``), the step is stored with the action taken
    (``info["shield_action"]``): in PPO's or A2C's rollout with its log-probability under the policy that chose,
    in DQN's replay buffer as it is. Pass it to ``learn(callback=...)``; with a VecEnv, each environment's step is
    rewritten on its own."""

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        replaced = [index for index, info in enumerate(infos) if info.get("shield_intervened")]
        if not replaced:
            return True
        # Both algorithms' loops store these very arrays after the callback: rewriting them in place is what
        # changes the stored step (DQN's buffer_actions is its actions array for a Discrete space).
        actions = self.locals["actions"]
        actions[replaced] = [infos[index]["shield_action"] for index in replaced]
        log_probs = self.locals.get("log_probs")
        if log_probs is not None:
            observations = obs_as_tensor(self.model._last_obs[replaced], self.model.device)
            with torch.no_grad():
                _, taken, _ = self.model.policy.evaluate_actions(
                    observations, torch.as_tensor(actions[replaced], device=self.model.device))
            log_probs[replaced] = taken
        return True
