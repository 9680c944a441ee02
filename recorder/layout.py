"""The MCAP layout the writer and the reader share: opcodes, record sizes, the magic, the chunk
record's fixed head and the CRC. No compiled code here, so that a reader that needs none
(`swarmlog info` on a small file) does not load numba for it."""

from __future__ import annotations

import struct

from isal import isal_zlib
from mcap.opcode import Opcode

MAGIC = b"\x89MCAP0\r\n"
OP_MESSAGE = int(Opcode.MESSAGE)  # plain ints: the kernels see them as constants
OP_MESSAGE_INDEX = int(Opcode.MESSAGE_INDEX)
RECORD_PREFIX = 9  # every record: opcode (1) + content length (8)
MESSAGE_FIXED = 22  # a message's content before its data: channel 2, sequence 4, log and publish time 8 + 8
MESSAGE_HEADER = RECORD_PREFIX + MESSAGE_FIXED
INDEX_ENTRY = 16  # a message-index entry: log time 8 + offset 8
TICK_MESSAGES = 4  # records a tick may write: robot states, fsm, messages, events
# a chunk record's fixed head: message start and end time, uncompressed size, CRC, and the
# length of the compression name that follows
CHUNK_HEAD = struct.Struct("<QQQII")
crc32 = isal_zlib.crc32  # the zlib CRC-32 MCAP uses, about 15x faster than zlib's here
OVER_BUDGET = -(1 << 62)  # a chunk split: more records than the rows it was given (refused)
