"""The array types the public API is annotated with (``numpy.typing``).

``ArrayLike`` for inputs (lists, tuples, any numeric ndarray), ``FloatArray`` and
``BoolArray`` for what the core returns (float64 and bool ndarrays).
"""
from typing import Any

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]
#: Any ndarray (raw samples keep their dtype: uint8 counts, float g...).
AnyArray = npt.NDArray[Any]
