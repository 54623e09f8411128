"""``UAVEpochBasedTrainLoop``: an epoch-based training loop that a killed run resumes
where it stopped, to the same weights as an uninterrupted run.

mmengine 0.10.7's ``EpochBasedTrainLoop`` restarts a resumed epoch from its first batch
(only the counters come back from the checkpoint), and the random state after a restart
is the fresh process's. This loop (1) skips the batches of the current epoch that were
trained before the checkpoint (the sampler's order is a function of seed and epoch, so the
remaining batches are the same), and (2) reseeds ``random``, numpy and torch before every
batch is fetched from ``(seed, epoch, batch index)``, so the augmentation of batch k and
the dropout of iteration k do not depend on what ran before in the process.
"""
import random

import numpy as np
import torch
from mmengine.runner import EpochBasedTrainLoop

from mmdet3d.registry import LOOPS

#: numpy seeds are 32-bit
_SEED_MOD = 2 ** 32


def batch_seed(seed: int, epoch: int, index: int) -> int:
    """The seed set before fetching batch ``index`` of ``epoch``."""
    return int(np.random.SeedSequence([seed % _SEED_MOD, epoch, index]).generate_state(1)[0])


def reseed(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % _SEED_MOD)
    torch.manual_seed(seed)


@LOOPS.register_module()
class UAVEpochBasedTrainLoop(EpochBasedTrainLoop):
    """``EpochBasedTrainLoop`` (same arguments) with mid-epoch resume and per-batch
    seeding (module docstring); ``reseed_per_batch=False`` keeps mmengine's random
    state (then a resumed run is not bit-identical)."""

    def __init__(self, *args, reseed_per_batch: bool = True, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.reseed_per_batch = reseed_per_batch

    def _reseed(self, index: int) -> None:
        if self.reseed_per_batch and self.runner.seed is not None:
            reseed(batch_seed(self.runner.seed, self._epoch, index))

    def run_epoch(self) -> None:
        """The parent's epoch with the skip and the seeding written in (its loop body is
        where both go, so it cannot be reached through ``super()``)."""
        done = self._iter - self._epoch * len(self.dataloader)   # > 0 after a resume
        self.runner.call_hook('before_train_epoch')
        self.runner.model.train()
        self._reseed(0)
        for idx, data_batch in enumerate(self.dataloader):
            if idx >= done:
                self.run_iter(idx, data_batch)
            self._reseed(idx + 1)
        self.runner.call_hook('after_train_epoch')
        self._epoch += 1
