// Independent reader of clearmon MCAP logs (TypeScript @mcap/core, protobufjs).
//
// usage: node read_mcap.cjs FILE.mcap [indexed|stream]
// Prints one JSON object: message counts per topic, schema encodings, and checks that the
// first frame decodes with the file's own protobuf schema and that records parse as JSON.
"use strict";
const fs = require("fs");
const { McapIndexedReader, McapStreamReader } = require("@mcap/core");
const fzstd = require("fzstd");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

const decompressHandlers = {
  zstd: (buffer, decompressedSize) => fzstd.decompress(buffer, new Uint8Array(Number(decompressedSize))),
};

function summarize(schemas, channels, messages) {
  const counts = {};
  const encodings = {};
  const decoded = {};
  const types = {};
  for (const msg of messages) {
    const ch = channels.get(msg.channelId);
    counts[ch.topic] = (counts[ch.topic] || 0) + 1;
    if (decoded[ch.topic] !== undefined) continue;
    const schema = schemas.get(ch.schemaId);
    encodings[ch.topic] = `${ch.messageEncoding}/${schema.encoding}`;
    if (ch.messageEncoding === "protobuf") {
      if (!types[schema.id]) {
        const set = descriptor.FileDescriptorSet.decode(schema.data);
        types[schema.id] = protobuf.Root.fromDescriptor(set).lookupType(schema.name);
      }
      const m = types[schema.id].toObject(types[schema.id].decode(msg.data), { longs: String });
      decoded[ch.topic] = {
        seq: m.seq, start_ns: m.start_ns ?? m.startNs, n_samples: m.n_samples ?? m.nSamples,
        samples: m.samples.length, first: m.samples[0], sensor: m.sensor,
        sample_rate_hz: m.sample_rate_hz ?? m.sampleRateHz, rpm: m.rpm,
      };
    } else {
      const obj = JSON.parse(new TextDecoder().decode(msg.data));
      decoded[ch.topic] = { bearing: obj.bearing, msb_se: obj.indicators.msb_se };
    }
  }
  return { counts, encodings, decoded };
}

async function readIndexed(path) {
  const data = fs.readFileSync(path);
  const readable = {
    size: async () => BigInt(data.length),
    read: async (offset, size) => data.subarray(Number(offset), Number(offset + size)),
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  const messages = [];
  for await (const msg of reader.readMessages()) messages.push(msg);
  const meta = [];
  for await (const m of reader.readMetadata()) meta.push(m.name);
  return { ...summarize(reader.schemasById, reader.channelsById, messages), metadata: meta };
}

function readStream(path) {
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  reader.append(fs.readFileSync(path));
  const schemas = new Map();
  const channels = new Map();
  const messages = [];
  const meta = [];
  let error = null;
  let rec;
  try {
    while ((rec = reader.nextRecord()) !== undefined) {
      if (rec.type === "Schema") schemas.set(rec.id, rec);
      else if (rec.type === "Channel") channels.set(rec.id, rec);
      else if (rec.type === "Message") messages.push(rec);
      else if (rec.type === "Metadata") meta.push(rec.name);
    }
  } catch (e) {
    error = String(e);
  }
  return { ...summarize(schemas, channels, messages), metadata: meta, done: reader.done(), error };
}

async function main() {
  const [path, mode = "indexed"] = process.argv.slice(2);
  const out = mode === "stream" ? readStream(path) : await readIndexed(path);
  process.stdout.write(JSON.stringify(out) + "\n");
}

main().catch((e) => {
  process.stderr.write(String(e && e.stack ? e.stack : e) + "\n");
  process.exit(1);
});
