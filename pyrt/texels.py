"""Texel storage: how the images of a scene's textures lie in its one texel buffer (device half:
kernels/textures.cl texel_fetch).

Every image is loaded as float32 RGBA (pyrt/textures.py load_image) and stored in the smallest
of these formats that gives those texels back bit for bit, decided on the texels themselves:

- ``TEXEL_GRAY8``: one byte per texel where R = G = B, A = 1 and every value is an entry of a
  decode table (below): 8-bit gray images.
- ``TEXEL_RGBA8``: 4 bytes per texel where R, G, B are entries of one decode table and A of the
  linear one: 8-bit color images.
- ``TEXEL_GRAY32F``: one float where R = G = B and A = 1: gray float images (an EXR's Y channel,
  16-bit gray PNGs).
- ``TEXEL_RGBA32F``: 4 floats: everything else (EXR and HDR color, the CIE 1931 table).

An 8-bit format's codes index a decode table: the sRGB decoding of k / 255 (``TEXEL_SRGB`` set:
pyrt/textures.py srgb_decode, as load_image applies it) or k / 255 itself (raw images, and
alpha), both rounded to float32 as load_image rounds them, so a lookup reads the float that
load_image made. Where an 8-bit image exists, the buffer starts with the two tables (words
0-255: sRGB, 256-511: linear). Each image starts at a multiple of 4 words (16 bytes, so float4
and uchar4 loads are aligned); ``offset`` counts 32-bit words. The kernels compile the fetch of
each format only where a scene has an image of it (``kernel_flags``).
"""

from __future__ import annotations

from collections.abc import Set

import numpy as np

from . import layout

TABLE_WORDS = 512  # the sRGB and the linear decode tables, 256 floats each


def decode_tables() -> tuple[np.ndarray, np.ndarray]:
    """(sRGB, linear) float32 decode tables of the 8-bit codes 0..255, as load_image decodes."""
    from .textures import srgb_decode

    codes = np.arange(256, dtype=np.float64) / 255.0
    return srgb_decode(codes).astype(np.float32), codes.astype(np.float32)


def _codes(values: np.ndarray, table: np.ndarray) -> np.ndarray | None:
    """uint8 codes k with table[k] == values exactly (table strictly increasing), or None."""
    flat = values.ravel()
    for part in (flat[:4096], flat):  # a float image usually fails on its first texels
        k = np.minimum(np.searchsorted(table, part), 255)
        if not np.array_equal(table[k], part):
            return None
    return k.astype(np.uint8).reshape(values.shape)


def encode(image: np.ndarray, compact: bool = True) -> tuple[int, np.ndarray]:
    """(format, the image's words as float32, padded to a multiple of 4) of an (H, W, 4)
    float32 image; ``compact=False`` keeps every image as TEXEL_RGBA32F."""
    rgba = np.asarray(image, dtype=np.float32)
    gray = (
        compact
        and np.array_equal(rgba[..., 0], rgba[..., 1])
        and np.array_equal(rgba[..., 0], rgba[..., 2])
        and bool(np.all(rgba[..., 3] == 1.0))
    )
    data: np.ndarray | None = None
    fmt = layout.TEXEL_RGBA32F
    if compact:
        srgb, linear = decode_tables()
        for table, srgb_bit in ((srgb, layout.TEXEL_SRGB), (linear, 0)):
            codes = _codes(rgba[..., 0] if gray else rgba[..., :3], table)
            if codes is None:
                continue
            if gray:
                fmt, data = layout.TEXEL_GRAY8 | srgb_bit, codes
                break
            alpha = _codes(rgba[..., 3], linear)
            if alpha is not None:
                fmt, data = layout.TEXEL_RGBA8 | srgb_bit, np.dstack([codes, alpha])
                break
    if data is None and gray:
        fmt, data = layout.TEXEL_GRAY32F, rgba[..., 0]
    if data is None:
        data = rgba
    raw = np.ascontiguousarray(data).view(np.uint8).ravel()
    raw = np.pad(raw, (0, -len(raw) % 16))
    return fmt, raw.view(np.float32)


def pack(
    images: list[np.ndarray], compact: bool = True, sizes_only: Set[int] = frozenset()
) -> tuple[np.ndarray, np.ndarray]:
    """(the image table, layout.TEXTURE_IMAGE; the texel buffer, float32 words) of images;
    the images in ``sizes_only`` get a record with their size and no texels (offset 0)."""
    table = np.zeros(max(len(images), 1), dtype=layout.TEXTURE_IMAGE)
    empty = (layout.TEXEL_RGBA32F, np.zeros(0, dtype=np.float32))
    encoded = [
        empty if i in sizes_only else encode(image, compact) for i, image in enumerate(images)
    ]
    chunks = []
    if any(fmt & layout.TEXEL_FORMAT_MASK in EIGHT_BIT for fmt, _ in encoded):
        chunks.extend(decode_tables())
    offset = sum(len(c) for c in chunks)
    for record, image, (fmt, words) in zip(table, images, encoded, strict=False):
        record["offset"], record["format"] = (offset if len(words) else 0), fmt
        record["height"], record["width"] = image.shape[:2]
        chunks.append(words)
        offset += len(words)
    if not chunks:
        return table, np.zeros(4, dtype=np.float32)
    return table, np.concatenate(chunks).astype(np.float32, copy=False)


EIGHT_BIT = (layout.TEXEL_RGBA8, layout.TEXEL_GRAY8)
FLAGS = {
    layout.TEXEL_GRAY8: "HAS_TEXELS_GRAY8",
    layout.TEXEL_RGBA8: "HAS_TEXELS_RGBA8",
    layout.TEXEL_GRAY32F: "HAS_TEXELS_GRAY32F",
}


def kernel_flags(table: np.ndarray) -> set[str]:
    """The fetches the kernels compile for this image table (TEXEL_RGBA32F always)."""
    formats = {int(f) & layout.TEXEL_FORMAT_MASK for f in table["format"]}
    return {flag for fmt, flag in FLAGS.items() if fmt in formats}
