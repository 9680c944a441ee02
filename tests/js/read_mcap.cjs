// Read a recording with Foxglove's reader (@mcap/core + @mcap/support) and decode every
// message through the schema embedded in the file. Prints a JSON summary.
const fs = require("fs");
const { McapIndexedReader } = require("@mcap/core");
const { loadDecompressHandlers, protobufFromBinaryDescriptor } = require("@mcap/support");

async function main() {
  const path = process.argv[2];
  const fd = await fs.promises.open(path, "r");
  const size = (await fd.stat()).size;
  const readable = {
    size: async () => BigInt(size),
    read: async (offset, length) => {
      const buf = Buffer.alloc(Number(length));
      await fd.read(buf, 0, Number(length), Number(offset));
      return new Uint8Array(buf.buffer, buf.byteOffset, buf.byteLength);
    },
  };
  const reader = await McapIndexedReader.Initialize({
    readable, decompressHandlers: await loadDecompressHandlers(),
  });
  const decoders = new Map();
  for (const [id, ch] of reader.channelsById) {
    const schema = reader.schemasById.get(ch.schemaId);
    if (ch.messageEncoding === "protobuf") {
      const root = protobufFromBinaryDescriptor(schema.data);
      const type = root.lookupType(schema.name);
      decoders.set(id, (data) => type.toObject(type.decode(data), { longs: Number, bytes: Array }));
    } else if (ch.messageEncoding === "json") {
      decoders.set(id, (data) => JSON.parse(new TextDecoder().decode(data)));
    } else {
      throw new Error(`unexpected encoding ${ch.messageEncoding}`);
    }
  }
  const counts = {};
  const first = {};
  let lastTick = -1;
  for await (const msg of reader.readMessages()) {
    const ch = reader.channelsById.get(msg.channelId);
    const obj = decoders.get(msg.channelId)(msg.data);
    counts[ch.topic] = (counts[ch.topic] || 0) + 1;
    if (!(ch.topic in first)) first[ch.topic] = obj;
    if (ch.topic === "/robots/state") lastTick = obj.tick || 0;
  }
  console.log(JSON.stringify({
    library: reader.header.library, profile: reader.header.profile, counts, lastTick,
    robotsFirst: { x: first["/robots/state"].x.length, stateBytes: first["/robots/state"].state.length },
    configSeed: first["/config"].seed,
    blobs: first["/world"].blobs.length,
  }));
  await fd.close();
}
main().catch((e) => { console.error(String(e && e.stack || e)); process.exit(1); });
