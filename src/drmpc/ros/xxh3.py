"""XXH3-128 (xxHash 0.8, default secret, seed 0) in pure Python: the hash rmw_zenoh names an entity by.

rmw_zenoh's GID of an entity is the XXH3-128 hash of its liveliness token's key expression, the low 64 bits
then the high 64 bits, each little-endian (``Entity`` in ``liveliness_utils.cpp``). A subscriber reports the
GID of the attachment as ``message_info.publisher_gid`` and the graph reports the hash of the token as the
endpoint's ``endpoint_gid`` (``ros2 topic info -v``), so the two agree only if the publisher hashes as
rmw_zenoh does. Written from the xxHash specification's portable (scalar) algorithm, every input-length
path (0, 1-3, 4-8, 9-16, 17-128, 129-240 bytes, and longer); tests/ros/test_xxh3.py checks it against the
reference implementation. Speed is no concern: one hash per endpoint, when it is declared.
"""

from __future__ import annotations

M64 = (1 << 64) - 1
M32 = (1 << 32) - 1
P32_1, P32_2, P32_3 = 0x9E3779B1, 0x85EBCA77, 0xC2B2AE3D
P64_1, P64_2, P64_3 = 0x9E3779B185EBCA87, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9
P64_4, P64_5 = 0x85EBCA77C2B2AE63, 0x27D4EB2F165667C5
MX1, MX2 = 0x165667919E3779F9, 0x9FB21C651E98DF25

#: the default 192-byte secret of XXH3
SECRET = bytes.fromhex(
    "b8fe6c3923a44bbe7c01812cf721ad1cded46de9839097db7240a4a4b7b3671f"
    "cb79e64eccc0e578825ad07dccff7221b8084674f743248ee03590e6813a264c"
    "3c2852bb91c300cb88d0658b1b532ea371644897a20df94e3819ef46a9deacd8"
    "a8fa763fe39c343ff9dcbbc7c70b4f1d8a51e04bcdb45931c89f7ec9d9787364"
    "eac5ac8334d3ebc3c581a0fffa1363eb170ddd51b7f0da49d316552629d4689e"
    "2b16be587d47a1fc8ff8b8d17ad031ce45cb3a8f95160428afd7fbcabb4b407e"
)


def _r64(b: bytes, i: int) -> int:
    return int.from_bytes(b[i : i + 8], "little")


def _r32(b: bytes, i: int) -> int:
    return int.from_bytes(b[i : i + 4], "little")


def _fold(a: int, b: int) -> int:
    """The 128-bit product of two 64-bit words, its halves xor-ed."""
    p = a * b
    return (p & M64) ^ (p >> 64)


def _avalanche(h: int) -> int:
    h ^= h >> 37
    h = (h * MX1) & M64
    return h ^ (h >> 32)


def _avalanche64(h: int) -> int:  # XXH64's
    h ^= h >> 33
    h = (h * P64_2) & M64
    h ^= h >> 29
    h = (h * P64_3) & M64
    return h ^ (h >> 32)


def _swap(x: int, n: int) -> int:
    return int.from_bytes(x.to_bytes(n, "little"), "big")


def _len_0to16(d: bytes) -> tuple[int, int]:
    n, k = len(d), SECRET
    if n > 8:
        lo_in, hi_in = _r64(d, 0), _r64(d, n - 8)
        p = (lo_in ^ hi_in ^ _r64(k, 32) ^ _r64(k, 40)) * P64_1
        mlo, mhi = ((p & M64) + ((n - 1) << 54)) & M64, p >> 64
        hi_in ^= _r64(k, 48) ^ _r64(k, 56)
        mhi = (mhi + hi_in + (hi_in & M32) * (P32_2 - 1)) & M64
        mlo ^= _swap(mhi, 8)
        p = mlo * P64_2
        hlo, hhi = p & M64, ((p >> 64) + mhi * P64_2) & M64
        return _avalanche(hlo), _avalanche(hhi)
    if n >= 4:
        keyed = (_r32(d, 0) + (_r32(d, n - 4) << 32)) ^ (_r64(k, 16) ^ _r64(k, 24))
        p = keyed * ((P64_1 + (n << 2)) & M64)
        lo, hi = p & M64, p >> 64
        hi = (hi + (lo << 1)) & M64
        lo ^= hi >> 3
        lo ^= lo >> 35
        lo = (lo * MX2) & M64
        lo ^= lo >> 28
        return lo, _avalanche(hi)
    if n:
        cl = (d[0] << 16) | (d[n >> 1] << 24) | d[n - 1] | (n << 8)
        sw = _swap(cl, 4)
        ch = ((sw << 13) | (sw >> 19)) & M32
        return _avalanche64(cl ^ _r32(k, 0) ^ _r32(k, 4)), _avalanche64(ch ^ _r32(k, 8) ^ _r32(k, 12))
    return _avalanche64(_r64(k, 64) ^ _r64(k, 72)), _avalanche64(_r64(k, 80) ^ _r64(k, 88))


def _mix16(d: bytes, i: int, s: int) -> int:
    return _fold(_r64(d, i) ^ _r64(SECRET, s), _r64(d, i + 8) ^ _r64(SECRET, s + 8))


def _mix32(acc: tuple[int, int], d: bytes, i1: int, i2: int, s: int) -> tuple[int, int]:
    lo, hi = acc
    lo = ((lo + _mix16(d, i1, s)) & M64) ^ ((_r64(d, i2) + _r64(d, i2 + 8)) & M64)
    hi = ((hi + _mix16(d, i2, s + 16)) & M64) ^ ((_r64(d, i1) + _r64(d, i1 + 8)) & M64)
    return lo, hi


def _finish(acc: tuple[int, int], n: int) -> tuple[int, int]:
    lo, hi = acc
    h_lo = (lo + hi) & M64
    h_hi = (lo * P64_1 + hi * P64_4 + n * P64_2) & M64
    return _avalanche(h_lo), (-_avalanche(h_hi)) & M64


def _len_17to240(d: bytes) -> tuple[int, int]:
    n = len(d)
    acc = ((n * P64_1) & M64, 0)
    if n <= 128:
        for j in (3, 2, 1, 0):  # 96, 64, 32, 0: the outer pairs first, as far as the input goes
            if n > 32 * j:
                acc = _mix32(acc, d, 16 * j, n - 16 * (j + 1), 32 * j)
        return _finish(acc, n)
    for i in range(32, 160, 32):
        acc = _mix32(acc, d, i - 32, i - 16, i - 32)
    acc = (_avalanche(acc[0]), _avalanche(acc[1]))
    for i in range(160, n + 1, 32):
        acc = _mix32(acc, d, i - 32, i - 16, 3 + i - 160)
    acc = _mix32(acc, d, n - 16, n - 32, 136 - 17 - 16)
    return _finish(acc, n)


def _accumulate(acc: list[int], d: bytes, i: int, s: int) -> None:
    """One 64-byte stripe at ``d[i:]`` with the secret from ``s``."""
    for lane in range(8):
        v = _r64(d, i + 8 * lane)
        key = v ^ _r64(SECRET, s + 8 * lane)
        acc[lane ^ 1] = (acc[lane ^ 1] + v) & M64
        acc[lane] = ((key & M32) * (key >> 32) + acc[lane]) & M64


def _merge(acc: list[int], s: int, start: int) -> int:
    r = start
    for i in range(4):
        r += _fold(acc[2 * i] ^ _r64(SECRET, s + 16 * i), acc[2 * i + 1] ^ _r64(SECRET, s + 16 * i + 8))
    return _avalanche(r & M64)


def _long(d: bytes) -> tuple[int, int]:
    n = len(d)
    acc = [P32_3, P64_1, P64_2, P64_3, P64_4, P32_2, P64_5, P32_1]
    per_block = (len(SECRET) - 64) // 8
    block = 64 * per_block
    blocks = (n - 1) // block
    for b in range(blocks):
        for k in range(per_block):
            _accumulate(acc, d, b * block + 64 * k, 8 * k)
        for lane in range(8):  # scramble
            a = acc[lane]
            a ^= a >> 47
            a ^= _r64(SECRET, len(SECRET) - 64 + 8 * lane)
            acc[lane] = (a * P32_1) & M64
    for k in range(((n - 1) - block * blocks) // 64):
        _accumulate(acc, d, blocks * block + 64 * k, 8 * k)
    _accumulate(acc, d, n - 64, len(SECRET) - 64 - 7)
    lo = _merge(acc, 11, (n * P64_1) & M64)
    hi = _merge(acc, len(SECRET) - 64 - 11, ~(n * P64_2) & M64)
    return lo, hi


def xxh3_128(data: bytes) -> tuple[int, int]:
    """``(low64, high64)`` of XXH3-128 of ``data``."""
    d = bytes(data)
    if len(d) <= 16:
        return _len_0to16(d)
    if len(d) <= 240:
        return _len_17to240(d)
    return _long(d)


def gid(text: str) -> bytes:
    """rmw_zenoh's 16-byte GID of a liveliness token: XXH3-128, low then high half, little-endian each."""
    lo, hi = xxh3_128(text.encode())
    return lo.to_bytes(8, "little") + hi.to_bytes(8, "little")
