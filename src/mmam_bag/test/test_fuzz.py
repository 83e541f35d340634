"""Truncated and corrupted bags: a clear BagError or intact recovered messages, nothing else."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from mmam_bag.reader import BagError, read_messages
from mmam_bag.writer import BagWriter

ACCEL = "/mmam/accel"
N_MESSAGES = 120


class StepClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def make_bag(path, storage, accel_message, compression="zstd"):
    clock = StepClock()
    with BagWriter(
        path, storage=storage, flush_period_s=0.1, clock=clock, fsync=False, compression=compression
    ) as writer:
        writer.add_topic(ACCEL, "mmam_msgs/msg/TipAcceleration")
        for k in range(N_MESSAGES):
            clock.now = k * 0.01  # a flush (MCAP chunk / sqlite commit) every ~10 messages
            writer.write_message(ACCEL, k, accel_message(k))
    return path / f"{path.name}_0.{'mcap' if storage == 'mcap' else 'db3'}"


def check_outcome(bag, strict: bool, storage: str):
    """Either BagError (naming the bag) or messages; never another exception type.

    MCAP chunks carry CRCs, so every MCAP message returned must be an unaltered original.
    sqlite3 has no checksums: a flipped byte inside a row's value can change it silently, so
    there only the exception contract is checked.
    """
    try:
        messages = list(read_messages(bag, recover=not strict))
    except BagError as exc:
        assert str(bag) in str(exc)
        return "error"
    decoded = []
    for message in messages:
        try:
            decoded.append((message.timestamp_ns, message.message))
        except BagError as exc:
            assert message.topic in str(exc)
            assert storage == "sqlite3"
    if storage == "mcap":
        stamps = [t for t, _m in decoded]
        assert len(set(stamps)) == len(stamps) == len(messages)
        for k, message in decoded:
            assert 0 <= k < N_MESSAGES
            assert message.acceleration == float(k) and message.header.frame_id == "tip"
    return "ok"


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_truncations(tmp_path, storage, accel_message):
    original = make_bag(tmp_path / "orig", storage, accel_message)
    data = original.read_bytes()
    rng = np.random.default_rng(1234)
    cuts = sorted(set(rng.integers(0, len(data), 60).tolist()) | {0, 1, 8, len(data) - 1})
    recovered_counts = []
    for cut in cuts:
        bag = tmp_path / f"cut{cut}"
        shutil.copytree(tmp_path / "orig", bag)
        target = bag / original.name
        target.write_bytes(data[:cut])
        assert check_outcome(bag, strict=True, storage=storage) == "error"  # a truncated bag is never read silently
        check_outcome(bag, strict=False, storage=storage)
        if storage == "mcap":
            recovered = list(read_messages(bag, recover=True)) if cut >= 8 else []
            recovered_counts.append(len(recovered))
            # Intact MCAP chunks give exactly a prefix of the original messages.
            assert [m.timestamp_ns for m in recovered] == list(range(len(recovered)))
    if storage == "mcap":
        # Recovery grows with the cut position (monotone) and reaches almost everything near the end.
        assert recovered_counts == sorted(recovered_counts)
        assert recovered_counts[-1] == N_MESSAGES


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_random_byte_flips(tmp_path, storage, accel_message):
    original = make_bag(tmp_path / "orig", storage, accel_message)
    data = original.read_bytes()
    rng = np.random.default_rng(99 if storage == "mcap" else 7)
    outcomes = {"error": 0, "ok": 0}
    bag = tmp_path / "flip"
    shutil.copytree(tmp_path / "orig", bag)
    target = bag / original.name
    for _case in range(120):
        corrupted = bytearray(data)
        for position in rng.integers(0, len(data), int(rng.integers(1, 4))):
            corrupted[position] ^= int(rng.integers(1, 256))
        target.write_bytes(bytes(corrupted))
        outcomes[check_outcome(bag, strict=True, storage=storage)] += 1
        check_outcome(bag, strict=False, storage=storage)
    assert outcomes["error"] > 0


def test_mcap_flip_inside_a_chunk_is_detected_and_only_that_chunk_is_lost(tmp_path, accel_message):
    from mmam_bag.mcap_scan import scan_mcap

    original = make_bag(tmp_path / "orig", "mcap", accel_message, compression="none")
    data = bytearray(original.read_bytes())
    # The payload of message k=55 sits in a middle chunk: find its acceleration (float64 55.0).
    import struct

    position = bytes(data).find(struct.pack("<d", 55.0))
    assert position > 0
    data[position] ^= 0xFF
    original.write_bytes(bytes(data))
    with pytest.raises(BagError, match="chunk CRC mismatch"):
        list(read_messages(tmp_path / "orig"))
    recovered = [m.timestamp_ns for m in read_messages(tmp_path / "orig", recover=True)]
    missing = sorted(set(range(N_MESSAGES)) - set(recovered))
    assert 55 in missing and 0 < len(missing) <= 12  # one chunk of ~10 messages
    assert missing == list(range(missing[0], missing[-1] + 1))
    assert scan_mcap(original).has_footer
