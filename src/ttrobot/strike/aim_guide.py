"""The aim search's learnt guide (our own: the search amortised by two small MLPs, run as the landing model is: ``LandingMLP.fast``).

The full search (:meth:`ttrobot.strike.aim.AimPlanner.aims`) scores every one of its ``[strike] aim_candidates`` (256)
Latin-hypercube actions through the physics prior and the landing model, then refines the best twice (2 x 64): 384
actions, most of the decision's CPU time. The guide learns from that search's own answers (balls of the launcher,
targets over the opponent's half: :func:`ttrobot.strike.aim_train.fit_guide`, run by ``ttrobot train aim``):

* the **ranker** predicts the search's cost of each candidate (its square root, clipped at 1 m) from the ball's
  features and the target; the guided search scores only its ``[strike] aim_guide_rows`` best (16);
* the **inverse** predicts where the full search ends (its refined action); it is scored beside them.

The best of those is refined as the full search refines (:meth:`AimPlanner.guided`): 145 actions, not 384. The
ranker's output is one cost per candidate, not one action, so a ball whose good actions lie in two separate places
keeps both (an inverse alone averages them: measured, its action alone has a median predicted error of 13 cm). The
guide only chooses where to look: every action it proposes is scored by the same prior and landing model as before.
Its tensors are in the aim planner's safetensors file (``guide_rank_*``, ``guide_inv_*``), its figures on the card.
"""

from __future__ import annotations

import numpy as np

from ttrobot.errors import ModelError

RANK, INVERSE = "guide_rank_", "guide_inv_"
"""The two networks' tensor prefixes in ``aim.safetensors``."""


class SearchGuide:
    """The ranker and the inverse of an aim planner's tensors (see the module docstring).

    Args:
        tensors: the planner's tensors (those under :data:`RANK` and :data:`INVERSE`).
        n_inputs: the ball's features + 2 (the target's x, y, in the forehand's frame).
        n_candidates: the search's candidates (the ranker has one output each).
        n_actions: the action's size (the inverse's output).
    """

    def __init__(self, tensors: dict[str, np.ndarray], n_inputs: int, n_candidates: int, n_actions: int) -> None:
        # the aim planner's MLP and its tensors' names (here, not at the top: aim.py imports this module)
        from ttrobot.strike.aim import _MLP_TENSORS, LandingMLP  # noqa: PLC0415

        nets = []
        for pre, n_out in ((RANK, n_candidates), (INVERSE, n_actions)):
            t = {k: tensors[pre + k] for k in _MLP_TENSORS if pre + k in tensors}
            if len(t) != len(_MLP_TENSORS):
                raise ModelError(f"the aim planner's guide lacks tensors {[pre + k for k in _MLP_TENSORS if k not in t]}; train the "
                                 "aim planner again (`ttrobot train aim`), or set [strike] aim_guide_rows = 0")
            if t["W1"].shape[0] != n_inputs or t["W3"].shape[1] != n_out or t["y_mean"].shape != (n_out,):
                raise ModelError(f"the aim planner's guide ({pre}*) maps {t['W1'].shape[0]} inputs to {t['W3'].shape[1]} "
                                 f"outputs; this planner needs {n_inputs} -> {n_out} (another [strike] aim_candidates or "
                                 "feature set): train the aim planner again, or set [strike] aim_guide_rows = 0")
            if not all(np.all(np.isfinite(v)) for v in t.values()):
                raise ModelError("the aim planner's guide holds non-finite weights; train the aim planner again")
            nets.append(LandingMLP(t))
        self.rank, self.inverse = nets
        self.x = np.zeros((1, n_inputs), dtype=np.float32)
        """The input row (the ball's features, then the target), filled by the caller."""

    @staticmethod
    def present(tensors: dict[str, np.ndarray]) -> bool:
        """The tensors hold a guide (a planner trained before the guide has none: it runs the full search)."""
        return any(k.startswith(RANK) for k in tensors)

    def __call__(self) -> tuple[np.ndarray, np.ndarray]:
        """The ranker's predicted cost of every candidate (n_candidates,) and the inverse's action (n_actions,),
        for the row :attr:`x`."""
        return self.rank.fast(self.x)[0], self.inverse.fast(self.x)[0]
