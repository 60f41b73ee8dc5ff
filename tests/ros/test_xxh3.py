"""drmpc.ros.xxh3 against the reference XXH3-128 (xxHash 0.8): every input-length path gives the reference's
hash, so an agent's GIDs are those rmw_zenoh computes from its tokens.

The table holds the hashes the reference implementation (the ``xxhash`` package, 4.1.0, ``xxh3_128_intdigest``)
gives for a fixed byte pattern at each length where XXH3 changes path; when ``xxhash`` is installed the test also
compares 400 random inputs of every length class with it."""

from __future__ import annotations

import random

import pytest

from drmpc.ros import wire
from drmpc.ros.xxh3 import gid, xxh3_128

REFERENCE = [  # (length, hash as high64 << 64 | low64), from the reference implementation
    (0, 0x99AA06D3014798D86001C324468D497F),
    (1, 0x495B62073EF70CA44C5CCA45D0F4811F),
    (3, 0x46F66CB93538156515F7093B173D005C),
    (4, 0x7FEFEEFFB4D0EAB3B987CA5D9241572A),
    (8, 0x803C675A846CC6C256BB836CEB6D4BAA),
    (9, 0x365644C233FFE5C213AF585C9BF5827D),
    (16, 0xDA917C385CC874C00D463CB04CEFFBAF),
    (17, 0xD443578F2C4E2FB495C34448580E19C8),
    (32, 0x7E6BB3A654986C3373367E068A010989),
    (33, 0x97FBF3CE109F139623A0B885A7DAC302),
    (64, 0x3515800F003DDBD064524FE2047012DF),
    (65, 0x7FD00229A220A25B3B589AD4300EC5D5),
    (96, 0x0F5FDAFE3C60A2BA6AAA14172A8F6957),
    (97, 0x203FB0B6F9A8419AAEDFB1405F779A9D),
    (128, 0x22C34350373A38AE5B77925B2C683A12),
    (129, 0xC4A7D8F7893F2090D6D9E73553568BE1),
    (160, 0x3C1FD79640CF3C229DF001F621092150),
    (192, 0x40503B1B9D3D611E5F3D8D1C640EAA77),
    (240, 0xE29D70B8920FD24BC6ED4333F79384F8),
    (241, 0xF91B3CB8ED0FA91A07525DBC14902C7F),
    (1024, 0xF53A1B1E9F1EFEDFE2898655DB7BC9EE),
    (1025, 0xA906CCA0F6E772A7134C652BA3D6FB9E),
    (2500, 0x89E40EB74ABD8372F5B551824D6088FC),
]


def pattern(n: int) -> bytes:
    return bytes((i * 31 + 7) % 251 for i in range(n))


@pytest.mark.parametrize(("n", "expected"), REFERENCE, ids=[str(n) for n, _ in REFERENCE])
def test_xxh3_128_equals_the_reference_at_every_path(n, expected):
    lo, hi = xxh3_128(pattern(n))
    assert (hi << 64) | lo == expected


def test_the_gid_of_a_token_is_its_xxh3_low_then_high_little_endian():
    token = (
        "@ros2_lv/0/0123456789abcdef0123456789abcdef/0/1/MP/%/%a1/drmpc/%a1%pose/geometry_msgs::msg::dds_::"
        "PoseStamped_/RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8/::,10:,:,:,,"
    )
    ref = 0x60A33FA4A5CD40A8CDC412F840C6A571  # the reference's hash of these 195 bytes
    assert gid(token) == (ref & (2**64 - 1)).to_bytes(8, "little") + (ref >> 64).to_bytes(8, "little")
    assert wire.entity_gid(token) == gid(token)


def test_random_inputs_against_the_reference_package():
    xxhash = pytest.importorskip("xxhash", reason="the reference implementation (pip install xxhash)")
    rng = random.Random(14)
    for n in [*range(0, 260, 7), 300, 1023, 1024, 1025, 2049]:
        for _ in range(8):
            d = rng.randbytes(n)
            lo, hi = xxh3_128(d)
            assert (hi << 64) | lo == xxhash.xxh3_128_intdigest(d), n
