"""``UAVRunner``: mmengine's ``Runner`` whose checkpoint loading names the file at fault.

A truncated or foreign file otherwise surfaces as torch's ``PytorchStreamReader failed
reading zip archive`` or a bare ``KeyError: 'meta'`` deep in ``resume``.
"""
import pickle
import zipfile

from mmengine.runner import Runner

from mmdet3d.registry import RUNNERS


class CheckpointError(RuntimeError):
    """An unreadable or unsuitable checkpoint; the message starts with its path."""


@RUNNERS.register_module()
class UAVRunner(Runner):
    """``Runner`` (same arguments) with checkpoint errors that name the file."""

    def load_checkpoint(self, filename: str, *args, **kwargs):
        try:
            checkpoint = super().load_checkpoint(filename, *args, **kwargs)
        except (RuntimeError, EOFError, OSError, ValueError, pickle.UnpicklingError,
                zipfile.BadZipFile) as e:
            raise CheckpointError(f'{filename}: cannot read the checkpoint (truncated or '
                                  f'not a torch checkpoint): {type(e).__name__}: {e}') from e
        if not isinstance(checkpoint, dict):
            raise CheckpointError(f'{filename}: not a checkpoint dict (got '
                                  f'{type(checkpoint).__name__})')
        return checkpoint

    def resume(self, filename: str, *args, **kwargs) -> None:
        try:
            super().resume(filename, *args, **kwargs)
        except KeyError as e:
            raise CheckpointError(f'{filename}: cannot resume from it: no {e} entry (a '
                                  'weights-only file? load_from takes those)') from e
