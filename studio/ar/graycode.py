"""Gray-code structured light, generated and decoded in numpy.

The sequence: all white, all black, then for each bit of the column code (most significant first) the
pattern and its inverse, then the same for the row code. A camera pixel is decoded where it is lit
(white − black ≥ `min_lit`) and at most one bit per axis is ambiguous (|pattern − inverse| <
`min_contrast` of white − black): adjacent Gray codes differ in one bit, so a pixel on a stripe edge
still decodes to one of the two columns it straddles. Elsewhere `valid` is False and x, y are -1.
"""

from __future__ import annotations

import numpy as np

MIN_LIT = 15.0
MIN_CONTRAST = 0.03


def _bits(n: int) -> int:
    return max(1, int(np.ceil(np.log2(n))))


def pattern_count(width: int, height: int) -> int:
    return 2 + 2 * (_bits(width) + _bits(height))


def _check_size(width, height, where: str) -> tuple[int, int]:
    if not all(isinstance(v, (int, np.integer)) and 2 <= v <= 16384 for v in (width, height)):
        raise ValueError(f"{where}: width and height must be integers within 2 and 16384, got {width}, {height}")
    return int(width), int(height)


def gray_code_patterns(width: int, height: int) -> list[np.ndarray]:
    """The images (height, width) uint8 to project, in order."""
    width, height = _check_size(width, height, "gray_code_patterns")
    gx = np.arange(width) ^ (np.arange(width) >> 1)
    gy = np.arange(height) ^ (np.arange(height) >> 1)
    images = [np.full((height, width), 255, np.uint8), np.zeros((height, width), np.uint8)]
    for codes, nbits, horizontal in ((gx, _bits(width), True), (gy, _bits(height), False)):
        for bit in reversed(range(nbits)):
            stripe = (((codes >> bit) & 1) * 255).astype(np.uint8)
            image = np.broadcast_to(stripe[None, :] if horizontal else stripe[:, None], (height, width))
            images += [np.ascontiguousarray(image), 255 - image]
    return images


def _gray_to_binary(gray: np.ndarray, nbits: int) -> np.ndarray:
    binary = gray.copy()
    shift = 1
    while shift < nbits:
        binary ^= binary >> shift
        shift *= 2
    return binary


def _as_gray(image, index: int) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = a[..., :3].mean(axis=2)
    if a.ndim != 2:
        raise ValueError(f"captures[{index}]: must be a 2-D image (or 3-channel colour), got shape {a.shape}")
    return a.astype(np.float32)


def decode_gray_code(captures, projector_size: tuple[int, int], min_lit: float = MIN_LIT,
                     min_contrast: float = MIN_CONTRAST) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera images of `gray_code_patterns(*projector_size)`, in the same order → (x, y, valid), each
    of the camera image's shape: the projector column and row each camera pixel sees."""
    width, height = _check_size(*projector_size, "projector_size")
    captures = list(captures)
    need = pattern_count(width, height)
    if len(captures) != need:
        raise ValueError(f"captures: a {width}x{height} projector needs {need} images "
                         f"(white, black, {_bits(width)} column and {_bits(height)} row bits with inverses), "
                         f"got {len(captures)}")
    white, black = _as_gray(captures[0], 0), _as_gray(captures[1], 1)
    for i, c in enumerate(captures):
        if np.shape(c)[:2] != white.shape:
            raise ValueError(f"captures[{i}]: shape {np.shape(c)[:2]} differs from the first image's {white.shape}")
    span = white - black
    valid = span >= min_lit
    threshold = min_contrast * np.maximum(span, 1.0)
    index = 2
    decoded = []
    for nbits in (_bits(width), _bits(height)):
        gray = np.zeros(white.shape, np.int64)
        ambiguous = np.zeros(white.shape, np.int8)
        for _ in range(nbits):
            diff = _as_gray(captures[index], index) - _as_gray(captures[index + 1], index + 1)
            ambiguous += np.abs(diff) < threshold
            gray = (gray << 1) | (diff > 0)
            index += 2
        valid &= ambiguous <= 1
        decoded.append(_gray_to_binary(gray, nbits))
    x, y = decoded
    valid &= (x < width) & (y < height)
    x, y = np.where(valid, x, -1).astype(np.int32), np.where(valid, y, -1).astype(np.int32)
    return x, y, valid
