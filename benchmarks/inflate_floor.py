"""The floor: walk a BLF's containers and inflate them with zlib, nothing else.

    python benchmarks/inflate_floor.py LOG.blf
"""

import struct
import sys
import zlib

OBJ = struct.Struct("<4sHHLL")


def main(path):
    total = 0
    with open(path, "rb") as f:
        header = f.read(144)
        f.seek(struct.unpack_from("<L", header, 4)[0])
        while True:
            base = f.read(16)
            if len(base) < 16:
                break
            _, _, _, size, otype = OBJ.unpack(base)
            body = f.read(size - 16)
            f.read(size % 4)
            if otype == 10 and struct.unpack_from("<H", body)[0] == 2:
                total += len(zlib.decompress(body[16:]))
    print(total)


if __name__ == "__main__":
    main(sys.argv[1])
