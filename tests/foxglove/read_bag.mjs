// Open an MCAP bag as the Foxglove app does (@mcap/core indexed reader with CRC checks,
// @foxglove/rosmsg ROS 2 schema parser, @foxglove/rosmsg2-serialization CDR reader) and print
// one JSON object: the header profile, each schema's parse result, each topic's message count,
// decode failures and the decoded messages at the sample positions asked for.
//   node read_bag.mjs FILE.mcap [SAMPLES_PER_TOPIC]
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";

const [file, samplesArg] = process.argv.slice(2);
const samples = Number(samplesArg ?? 3);
const handle = await open(file, "r");
const readable = {
  size: async () => BigInt((await handle.stat()).size),
  read: async (offset, size) => {
    const buffer = new Uint8Array(Number(size));
    await handle.read(buffer, 0, Number(size), Number(offset));
    return buffer;
  },
};

const plain = (value) => {
  if (typeof value === "bigint") return { bigint: value.toString() };
  if (ArrayBuffer.isView(value)) return Array.from(value, plain);
  if (Array.isArray(value)) return value.map(plain);
  if (value !== null && typeof value === "object") {
    return Object.fromEntries(Object.entries(value).map(([k, v]) => [k, plain(v)]));
  }
  if (typeof value === "number" && !Number.isFinite(value)) return { float: String(value) };
  return value;
};

const out = { profile: "", schemas: {}, topics: {}, metadata: [] };
try {
  const reader = await McapIndexedReader.Initialize({ readable });
  out.profile = reader.header.profile;
  const readers = new Map();
  for (const [id, schema] of reader.schemasById) {
    const text = new TextDecoder().decode(schema.data);
    const entry = { name: schema.name, encoding: schema.encoding, error: "" };
    try {
      readers.set(id, new MessageReader(parse(text, { ros2: true })));
    } catch (err) {
      entry.error = String(err?.message ?? err);
    }
    out.schemas[id] = entry;
  }
  const counts = new Map();
  for (const channel of reader.channelsById.values()) {
    const total = reader.statistics?.channelMessageCounts.get(channel.id) ?? 0n;
    counts.set(channel.id, Number(total));
    out.topics[channel.topic] = {
      schema: channel.schemaId,
      encoding: channel.messageEncoding,
      metadata: Object.fromEntries(channel.metadata),
      count: 0,
      decoded: 0,
      errors: [],
      samples: {},
    };
  }
  const seen = new Map();
  for await (const message of reader.readMessages({ validateCrcs: true })) {
    const channel = reader.channelsById.get(message.channelId);
    const topic = out.topics[channel.topic];
    const index = seen.get(channel.id) ?? 0;
    seen.set(channel.id, index + 1);
    topic.count += 1;
    const messageReader = readers.get(channel.schemaId);
    if (messageReader === undefined) continue;
    try {
      const value = messageReader.readMessage(message.data);
      topic.decoded += 1;
      const total = counts.get(channel.id);
      const wanted = new Set(
        Array.from({ length: samples }, (_, k) =>
          samples > 1 ? Math.round((k * (total - 1)) / (samples - 1)) : 0,
        ),
      );
      if (wanted.has(index)) topic.samples[index] = plain(value);
    } catch (err) {
      if (topic.errors.length < 3) topic.errors.push(`message ${index}: ${err?.message ?? err}`);
    }
  }
  for await (const record of reader.readMetadata()) {
    out.metadata.push({ name: record.name, keys: [...record.metadata.keys()] });
  }
} catch (err) {
  out.error = String(err?.message ?? err);
}
await handle.close();
process.stdout.write(JSON.stringify(out) + "\n");
