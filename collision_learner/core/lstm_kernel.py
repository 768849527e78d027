"""The collision LSTM's arithmetic, in C (``lstm_kernel.c``, compiled when the package is built): a training epoch of
mini-batch Adam, the logits of events, the logits of the whole all-events test set, and a batch's gradient (for the
tests against autograd). Each works on the network's parameters as one flat float32 array in PyTorch's
``named_parameters()`` order (``model.CollisionLSTM.flat_parameters``); why C, and what else was measured, is in
docs/design-notes.md."""

import ctypes

import numpy as np


def _load() -> ctypes.CDLL:
    try:
        from collision_learner.core import _lstm_kernel
    except ImportError as error:
        raise ImportError(f"the compiled LSTM kernel (collision_learner/core/_lstm_kernel) cannot be loaded ({error}): "
                          f"build the package first (bash scripts/setup.sh, or pip install -e .)") from None
    library = ctypes.CDLL(_lstm_kernel.__file__)
    address, number, count, single, double = (ctypes.c_void_p, ctypes.c_int, ctypes.c_int64, ctypes.c_float,
                                              ctypes.c_double)
    library.lstm_parameter_count.argtypes = [number]
    library.lstm_logits.argtypes = [address, number, address, count, number, address]
    library.lstm_logits_of_all_events.argtypes = [address, number, address, number, number, address, number, address]
    library.lstm_gradients.argtypes = [address, number, address, address, number, address, number, single, address]
    library.lstm_train_epoch.argtypes = [address, address, address, number, address, address, number, address, count,
                                         number, single, double, double, double, double, double, count]
    library.lstm_train_epoch.restype = count
    return library


_kernel = _load()


def parameter_count(hidden: int) -> int:
    return _kernel.lstm_parameter_count(hidden)


def _floats(array) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=np.float32)


def _checked(parameters: np.ndarray, hidden: int) -> int:
    """The address of the parameters, once they are what the kernel will read (it trusts the size it is given)."""
    if parameters.dtype != np.float32 or not parameters.flags.c_contiguous or parameters.ndim != 1:
        raise ValueError(f"the kernel takes the parameters as one contiguous float32 array, got {parameters.dtype} "
                         f"of shape {parameters.shape}")
    if parameters.size != parameter_count(hidden):
        raise ValueError(f"an LSTM of {hidden} units has {parameter_count(hidden)} parameters, got {parameters.size}")
    return parameters.ctypes.data


def _rows(indices, inputs: np.ndarray) -> np.ndarray:
    indices = np.ascontiguousarray(indices, dtype=np.int64)
    if indices.size and (indices.min() < 0 or indices.max() >= len(inputs)):
        raise ValueError(f"row indices must lie in 0..{len(inputs) - 1}, got {indices.min()}..{indices.max()}")
    return indices


def _succeeded(result: int, what: str) -> int:
    if result < 0:
        raise MemoryError(f"the LSTM kernel could not allocate its working memory for {what}")
    return result


def logits(parameters: np.ndarray, hidden: int, inputs: np.ndarray) -> np.ndarray:
    """Logits of the scaled events ``inputs`` (N, n+1), one per row."""
    inputs = _floats(inputs)
    out = np.empty(len(inputs), dtype=np.float32)
    _succeeded(_kernel.lstm_logits(_checked(parameters, hidden), hidden, inputs.ctypes.data, len(inputs),
                                   inputs.shape[1], out.ctypes.data), f"{len(inputs):,} events")
    return out


def logits_of_all_events(parameters: np.ndarray, hidden: int, readings: np.ndarray, window: int,
                         speeds: np.ndarray) -> np.ndarray:
    """Logits of every event of ``window`` scaled readings, each one of ``readings``, and one of the scaled
    ``speeds``, in ``itertools.product``'s order (``events.all_events``); each shared prefix is computed once."""
    readings, speeds = _floats(readings), _floats(speeds)
    out = np.empty(len(readings) ** window * len(speeds), dtype=np.float32)
    _succeeded(_kernel.lstm_logits_of_all_events(_checked(parameters, hidden), hidden, readings.ctypes.data,
                                                 len(readings), window, speeds.ctypes.data, len(speeds),
                                                 out.ctypes.data), f"the {len(out):,} events of the test set")
    return out


def gradients(parameters: np.ndarray, hidden: int, inputs: np.ndarray, targets: np.ndarray, batch: np.ndarray,
              pos_weight: float) -> np.ndarray:
    """The gradient of the mean class-weighted BCE over the rows ``batch`` of ``inputs``, flat like the parameters."""
    inputs, targets = _floats(inputs), _floats(targets)
    batch = _rows(batch, inputs)
    out = np.empty_like(parameters)
    _succeeded(_kernel.lstm_gradients(_checked(parameters, hidden), hidden, inputs.ctypes.data, targets.ctypes.data,
                                      inputs.shape[1], batch.ctypes.data, len(batch), pos_weight, out.ctypes.data),
               f"a batch of {len(batch):,}")
    return out


def train_epoch(parameters: np.ndarray, first_moments: np.ndarray, second_moments: np.ndarray, hidden: int,
                inputs: np.ndarray, targets: np.ndarray, order: np.ndarray, batch_size: int, pos_weight: float,
                learning_rate: float, weight_decay: float, betas: tuple, eps: float, steps: int) -> int:
    """Adam steps over the mini-batches of ``order`` (``batch_size`` rows of ``inputs`` each, the last one what is
    left), updating the parameters and both moments in place; returns Adam's step count after them."""
    for moments in (first_moments, second_moments):
        if moments.dtype != np.float32 or not moments.flags.c_contiguous or moments.shape != parameters.shape:
            raise ValueError(f"Adam's moments must be float32 arrays shaped like the parameters {parameters.shape}")
    inputs, targets = _floats(inputs), _floats(targets)
    order = _rows(order, inputs)
    return _succeeded(_kernel.lstm_train_epoch(
        _checked(parameters, hidden), first_moments.ctypes.data, second_moments.ctypes.data, hidden,
        inputs.ctypes.data, targets.ctypes.data, inputs.shape[1], order.ctypes.data, len(order), batch_size,
        pos_weight, learning_rate, weight_decay, betas[0], betas[1], eps, steps), f"batches of {batch_size:,}")
