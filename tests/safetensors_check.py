#!/usr/bin/env python3
"""Reads a safetensors checkpoint with plain Python (json + struct + torch.frombuffer), checks
its layout the way the Hugging Face reader does, and prints every tensor.

A manual cross-check of learners/safetensors.cpp against PyTorch; no ctest depends on it.

    python3 tests/safetensors_check.py run/ckpt/model.safetensors
    python3 tests/safetensors_check.py --write out.safetensors   # a file for the C++ reader

--write lays the file out as the Hugging Face writer does (header keys sorted, no
__metadata__ first) so the C++ reader sees a layout it did not write itself.
(On Debian, python3-torch is in /usr/bin/python3, which may not be the python3 on PATH.)
"""
import hashlib
import json
import struct
import sys

import torch


def read(path):
    with open(path, "rb") as f:
        raw = bytearray(f.read())
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + n].decode("utf-8"))
    buffer_start = 8 + n
    meta = header.pop("__metadata__", {})
    tensors = {}
    covered = 0
    for name, info in sorted(header.items(), key=lambda kv: tuple(kv[1]["data_offsets"])):
        assert info["dtype"] == "F32", (name, info["dtype"])
        begin, end = info["data_offsets"]
        assert begin == covered, f"{name}: offsets {begin} not contiguous (expected {covered})"
        count = 1
        for d in info["shape"]:
            count *= d
        assert end - begin == 4 * count, (name, info)
        if count == 0:
            t = torch.empty(info["shape"], dtype=torch.float32)
        else:
            t = torch.frombuffer(raw, dtype=torch.float32, count=count, offset=buffer_start + begin)
            t = t.reshape(info["shape"]).clone()
        tensors[name] = t
        covered = end
    assert buffer_start + covered == len(raw), "trailing bytes or truncated"
    return n, meta, tensors, hashlib.sha256(raw).hexdigest()


def write(path):
    g = torch.Generator().manual_seed(0)
    tensors = {
        "b.weight": torch.randn(3, 4, generator=g),
        "a.bias": torch.tensor([1.5, -0.0, float("inf")]),
        "c.scalar": torch.tensor(2.25),
        "d.empty": torch.empty(0, 7),
    }
    header, data, offset = {}, b"", 0
    for name in sorted(tensors):
        values = tensors[name].flatten().tolist()
        b = struct.pack(f"<{len(values)}f", *values)
        header[name] = {"dtype": "F32", "shape": list(tensors[name].shape),
                        "data_offsets": [offset, offset + len(b)]}
        data += b
        offset += len(b)
    header["__metadata__"] = {"writer": "python \"json\"\n", "x": "\u65e5"}
    text = json.dumps(header, sort_keys=True).encode("utf-8")
    text += b" " * ((8 - (8 + len(text)) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)) + text + data)
    for name in sorted(tensors):
        print(name, list(tensors[name].shape), tensors[name].flatten().tolist())


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "--write":
        write(sys.argv[2])
        return
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    n, meta, tensors, digest = read(sys.argv[1])
    aligned = "aligned" if (8 + n) % 8 == 0 else "NOT aligned"
    print(f"header {n} bytes, tensor data starts at byte {8 + n} ({aligned})")
    print(f"sha256 {digest}")
    for k, v in meta.items():
        print(f"metadata {k!r} = {v!r}")
    for name, t in tensors.items():
        bits = t.flatten().view(torch.int32).tolist()
        print(name, list(t.shape), t.flatten().tolist(), [f"{b & 0xFFFFFFFF:08x}" for b in bits])


if __name__ == "__main__":
    main()
