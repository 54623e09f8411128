"""The one error type of the raw recording layout."""
from typing import Optional


class RecordingError(ValueError):
    """Bad or missing recording content. ``path`` is the file, ``field`` the entry at fault."""

    def __init__(self, path, field_name: str, message: str, sample: Optional[str] = None):
        self.path = str(path)
        self.field = field_name
        self.sample = sample
        self.message = message
        where = f'{self.path}'
        if sample is not None:
            where += f' (sample {sample})'
        super().__init__(f'{where}: field {field_name}: {message}')
