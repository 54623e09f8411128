"""``FrameFeatureCache``: the FPN levels of recently encoded frames, found again by their
pixels (``SRCFUAV(frame_cache_size=...)`` at test time).

A test split served in recording order gives sample k the frames ``2k, 2k - 1, 2k - 2,
2k - 3`` (key frames at 5 Hz, history at the 10 fps camera rate) and sample k + 1 half of
them again: ``SRCFUAV.predict`` re-encoded each camera frame twice (T times at
``key_hz = fps``). The cache hands back the features of an input image that is equal,
pixel for pixel, to one encoded before; the key is the preprocessed image itself, not a
path, so any pipeline (augmentation, undistortion, normalisation) is covered: a frame
preprocessed differently is a different input and is encoded again.

Lookup: a cheap fingerprint (shape, dtype and the sum of a strided subset of the pixels)
picks the candidates, ``torch.equal`` decides. Least recently used entries go first.
Cached features are detached; the owner clears the cache whenever its weights may have
changed (``SRCFUAV.train()``, ``load_state_dict``) and the cache clears itself when the
autocast state changes (bf16 and fp32 features are not interchangeable).

Shapes: C FPN channels, H_l x W_l level l, H x W the network input.
"""
from collections import OrderedDict
from typing import List, Optional, Tuple

import torch
from torch import Tensor

__all__ = ['FrameFeatureCache']

# pixels summed for the fingerprint: every FINGERPRINT_STRIDE-th value of the flat image
FINGERPRINT_STRIDE = 97


def _autocast_state() -> Tuple[tuple, ...]:
    """(enabled, dtype) of autocast on the CPU and on CUDA."""
    return tuple((torch.is_autocast_enabled(dev), torch.get_autocast_dtype(dev))
                 for dev in ('cpu', 'cuda'))


class FrameFeatureCache:
    """Args:
        max_frames (int): frames kept (>= 1); the least recently used is dropped.
    """

    def __init__(self, max_frames: int) -> None:
        if int(max_frames) < 1:
            raise ValueError(f'FrameFeatureCache: max_frames={max_frames} must be >= 1')
        self.max_frames = int(max_frames)
        self._entries: 'OrderedDict[int, tuple]' = OrderedDict()
        self._next_id = 0
        self._state = _autocast_state()
        self.hits = self.misses = 0

    def __len__(self) -> int:
        return len(self._entries)

    def clear(self) -> None:
        self._entries.clear()

    @staticmethod
    def fingerprint(img: Tensor) -> tuple:
        """``img (3, H, W)`` -> (shape, dtype, device, strided pixel sum)."""
        flat = img.detach().reshape(-1)[::FINGERPRINT_STRIDE]
        return tuple(img.shape), img.dtype, img.device, float(flat.double().sum())

    def _check_state(self) -> None:
        state = _autocast_state()
        if state != self._state:
            self.clear()
            self._state = state

    def get(self, img: Tensor, fp: Optional[tuple] = None) -> Optional[List[Tensor]]:
        """The cached levels ``[(C, H_l, W_l)]`` of an image equal to ``img (3, H, W)``, or
        None (counted in ``hits`` / ``misses``)."""
        self._check_state()
        fp = self.fingerprint(img) if fp is None else fp
        for key, (efp, eimg, feats) in self._entries.items():
            if efp == fp and torch.equal(eimg, img):
                self._entries.move_to_end(key)
                self.hits += 1
                return feats
        self.misses += 1
        return None

    def put(self, img: Tensor, feats: List[Tensor], fp: Optional[tuple] = None) -> None:
        """Keep ``img (3, H, W)`` and its levels ``[(C, H_l, W_l)]`` (detached)."""
        self._check_state()
        fp = self.fingerprint(img) if fp is None else fp
        self._entries[self._next_id] = (fp, img.detach().clone(),
                                        [f.detach() for f in feats])
        self._next_id += 1
        while len(self._entries) > self.max_frames:
            self._entries.popitem(last=False)
