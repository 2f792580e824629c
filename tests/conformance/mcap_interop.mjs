// Tidal's MCAP logs against the npm implementations, both ways:
//   1. for each compression (none, zstd, lz4), Tidal writes a log of every message type
//      (station and test package, several seeds each, many chunks, an attachment, metadata);
//      @mcap/core's indexed reader and its stream reader, CRCs validated, must read every
//      message, attachment and metadata record as written, and
//      @foxglove/rosmsg2-serialization must decode every message, with the schema stored in
//      the log, to the value Tidal published;
//   2. @mcap/core's writer writes logs (uncompressed and zstd chunks, with attachments and
//      metadata) that Tidal's reader must read message for message;
//   3. each check is shown to fail on a corrupted byte.
// Usage: node mcap_interop.mjs path/to/mcap_conformance WORK_DIR
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import zstd from "@foxglove/wasm-zstd";
import { McapIndexedReader, McapStreamReader, McapWriter, TempBuffer } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import { spawnSync } from "node:child_process";
import fs from "node:fs";
import path from "node:path";

import { differences, parseLossless, toJs } from "./values.mjs";

const [helper, workDir] = process.argv.slice(2);
if (!helper || !workDir) {
  console.error("usage: node mcap_interop.mjs path/to/mcap_conformance WORK_DIR");
  process.exit(2);
}
fs.mkdirSync(workDir, { recursive: true });
const decompressHandlers = await loadDecompressHandlers();
await zstd.isLoaded;

const hex = (bytes) => Buffer.from(bytes).toString("hex");
const text = (value) => (value?.text !== undefined ? value.text : String(value));

function run(...args) {
  const result = spawnSync(helper, args, { maxBuffer: 1 << 28, encoding: "utf8" });
  if (result.error) throw result.error;
  return { ok: result.status === 0, stdout: result.stdout, stderr: result.stderr.trim() };
}

const readable = (bytes) => ({
  size: async () => BigInt(bytes.length),
  read: async (offset, size) => bytes.subarray(Number(offset), Number(offset + size)),
});

// ---- 1. Tidal's logs read by @mcap/core, decoded by @foxglove/rosmsg2-serialization

// The problems found in `got` (messages as @mcap/core gives them) against Tidal's record
// of what it wrote; `decode` also decodes each message with its schema from the log.
// `compareBytes` false leaves the data to the decoder alone.
function compareMessages(got, expected, channels, schemas, { decode, compareBytes = true }) {
  const problems = [];
  if (got.length !== expected.length) problems.push(`${got.length} messages, expected ${expected.length}`);
  const readers = new Map();
  for (let i = 0; i < Math.min(got.length, expected.length); i++) {
    const message = got[i];
    const want = expected[i];
    const channel = channels.get(message.channelId);
    const schema = schemas.get(channel?.schemaId);
    const where = `message ${i} (${text(want.topic)} seq ${text(want.sequence)})`;
    const fields = [
      ["topic", channel?.topic, want.topic],
      ["sequence", message.sequence, want.sequence],
      ["log time", message.logTime, want.log_time],
      ["publish time", message.publishTime, want.publish_time],
      ["data", compareBytes ? hex(message.data) : "", compareBytes ? want.cdr_hex : ""],
      ["message encoding", channel?.messageEncoding, "cdr"],
      ["schema encoding", schema?.encoding, "ros2msg"],
      ["schema name", schema?.name, want.type],
      ["offered_qos_profiles", channel?.metadata.has("offered_qos_profiles"), true],
    ];
    for (const [name, a, b] of fields) {
      if (text(a) !== text(b)) problems.push(`${where}: ${name} ${text(a)}, expected ${text(b)}`);
    }
    if (!decode || !schema) continue;
    if (!readers.has(schema.id)) {
      const definitions = parse(new TextDecoder().decode(schema.data), { ros2: true });
      const byName = new Map(definitions.map((d) => [d.name ?? "", d.definitions]));
      readers.set(schema.id, { reader: new MessageReader(definitions), byName });
    }
    const { reader, byName } = readers.get(schema.id);
    try {
      const decoded = reader.readMessage(message.data);
      const out = [];
      differences(decoded, toJs("", want.value, byName), "", out);
      problems.push(...out.slice(0, 3).map((p) => `${where}: decoded ${p}`));
    } catch (error) {
      problems.push(`${where}: MessageReader threw ${error.message}`);
    }
  }
  return problems;
}

async function readIndexed(bytes, expected, { validateCrcs = true, compareBytes = true } = {}) {
  const reader = await McapIndexedReader.Initialize({ readable: readable(bytes), decompressHandlers });
  const got = [];
  for await (const message of reader.readMessages({ validateCrcs })) got.push(message);
  const problems = compareMessages(got, expected.messages, reader.channelsById, reader.schemasById, {
    decode: true,
    compareBytes,
  });
  if (reader.header.profile !== "ros2") problems.push(`profile ${reader.header.profile}, expected ros2`);
  if (reader.chunkIndexes.length < 2) problems.push(`${reader.chunkIndexes.length} chunks: the test wants several`);
  if (reader.statistics?.messageCount !== BigInt(expected.messages.length))
    problems.push(`statistics count ${reader.statistics?.messageCount} messages`);
  const attachments = [];
  for await (const a of reader.readAttachments({ validateCrcs })) attachments.push(a);
  const metadata = [];
  for await (const m of reader.readMetadata()) metadata.push(m);
  problems.push(...compareExtras(attachments, metadata, expected));
  return problems;
}

function compareExtras(attachments, metadata, expected) {
  const problems = [];
  const gotAttachments = attachments.map((a) => ({
    name: a.name, media_type: a.mediaType, log_time: String(a.logTime),
    create_time: String(a.createTime), data_hex: hex(a.data),
  }));
  const wantAttachments = expected.attachments.map((a) => Object.fromEntries(
    Object.entries(a).map(([k, v]) => [k, text(v)])));
  if (JSON.stringify(gotAttachments) !== JSON.stringify(wantAttachments))
    problems.push(`attachments ${JSON.stringify(gotAttachments)}, expected ${JSON.stringify(wantAttachments)}`);
  const gotMetadata = metadata.map((m) => ({ name: m.name, metadata: Object.fromEntries(m.metadata) }));
  const wantMetadata = expected.metadata.map((m) => ({
    name: text(m.name), metadata: Object.fromEntries(Object.entries(m.metadata).map(([k, v]) => [k, text(v)])),
  }));
  if (JSON.stringify(gotMetadata) !== JSON.stringify(wantMetadata))
    problems.push(`metadata ${JSON.stringify(gotMetadata)}, expected ${JSON.stringify(wantMetadata)}`);
  return problems;
}

function readStreamed(bytes, expected) {
  const reader = new McapStreamReader({ validateCrcs: true, decompressHandlers });
  reader.append(bytes);
  const messages = [];
  const attachments = [];
  const metadata = [];
  const channels = new Map();
  const schemas = new Map();
  let dataEnd = 0;
  for (let record; (record = reader.nextRecord()); ) {
    if (record.type === "Message") messages.push(record);
    if (record.type === "Channel") channels.set(record.id, record);
    if (record.type === "Schema") schemas.set(record.id, record);
    if (record.type === "Attachment") attachments.push(record);
    if (record.type === "Metadata") metadata.push(record);
    if (record.type === "DataEnd") dataEnd++;
  }
  const problems = [];
  if (!reader.done()) problems.push("the stream reader did not reach the end of the file");
  if (dataEnd !== 1) problems.push(`${dataEnd} Data End records`);
  messages.sort((a, b) => (a.logTime < b.logTime ? -1 : a.logTime > b.logTime ? 1 : 0));
  problems.push(...compareMessages(messages, expected.messages, channels, schemas, { decode: true }));
  problems.push(...compareExtras(attachments, metadata, expected));
  return problems;
}

// Runs `check`; its problems, or its exception, as a list.
async function problemsOf(check) {
  try {
    return await check();
  } catch (error) {
    return [`threw: ${error.message}`];
  }
}

let failed = 0;
const report = (what, problems) => {
  if (problems.length === 0) {
    console.log(`ok   ${what}`);
  } else {
    failed++;
    console.error(`FAIL ${what}\n  ${problems.slice(0, 12).join("\n  ")}`);
  }
};
// A control: the check must find a problem in the corrupted file.
const control = (what, problems) => {
  if (problems.length > 0) {
    console.log(`ok   control: ${what}: ${problems[0].slice(0, 150)}`);
  } else {
    failed++;
    console.error(`FAIL control: ${what} was not caught`);
  }
};

const tidalLogs = {};
for (const compression of ["none", "zstd", "lz4"]) {
  const file = path.join(workDir, `tidal-${compression}.mcap`);
  const result = run("write-log", file, compression);
  if (!result.ok) {
    report(`Tidal writes a ${compression} log`, [result.stderr]);
    continue;
  }
  const expected = parseLossless(result.stdout.trim());
  const bytes = fs.readFileSync(file);
  tidalLogs[compression] = { bytes, expected };
  const n = expected.messages.length;
  report(`@mcap/core indexed reader, Tidal ${compression} log, ${n} messages decoded`,
    await problemsOf(() => readIndexed(bytes, expected)));
  report(`@mcap/core stream reader, Tidal ${compression} log, ${n} messages decoded`,
    await problemsOf(() => readStreamed(bytes, expected)));
  report(`Tidal's reader, Tidal ${compression} log, ${n} messages`, readWithTidal(file, {
    messages: expected.messages.map((m) => ({
      topic: text(m.topic), sequence: Number(text(m.sequence)), log_time: text(m.log_time),
      publish_time: text(m.publish_time), data_hex: text(m.cdr_hex),
    })),
    attachments: expected.attachments.map((a) => Object.fromEntries(Object.entries(a).map(([k, v]) => [k, text(v)]))),
    metadata: expected.metadata.map((m) => ({
      name: text(m.name), metadata: Object.fromEntries(Object.entries(m.metadata).map(([k, v]) => [k, text(v)])),
    })),
  }));
}

if (tidalLogs.none && tidalLogs.zstd) {
  // A message's CDR bytes, changed (Primitives.raw_byte, CDR byte 5, so the value changes):
  // the CRCs catch it; without CRCs, and without comparing bytes, the decoded values do.
  const { bytes, expected } = tidalLogs.none;
  const primitives = expected.messages.find((m) => text(m.type).endsWith("/Primitives"));
  const at = bytes.indexOf(Buffer.from(primitives.cdr_hex, "hex")) + 5;
  const corrupted = Buffer.from(bytes);
  corrupted[at] ^= 0x01;
  control("a flipped CDR byte, indexed reader with CRCs", await problemsOf(() => readIndexed(corrupted, expected)));
  control("a flipped CDR byte, stream reader with CRCs", await problemsOf(() => readStreamed(corrupted, expected)));
  control("a flipped CDR byte, no CRCs, no byte comparison: the decoded values differ",
    await problemsOf(() => readIndexed(corrupted, expected, { validateCrcs: false, compareBytes: false })));
  // A byte of a zstd chunk's compressed records.
  const zstdLog = tidalLogs.zstd;
  const reader = await McapIndexedReader.Initialize({ readable: readable(zstdLog.bytes), decompressHandlers });
  const chunk = reader.chunkIndexes[1];
  const zstdCorrupted = Buffer.from(zstdLog.bytes);
  zstdCorrupted[Number(chunk.chunkStartOffset + chunk.chunkLength) - 40] ^= 0x10;
  control("a flipped byte in a zstd chunk, indexed reader",
    await problemsOf(() => readIndexed(zstdCorrupted, zstdLog.expected)));
  // An attachment byte: the attachment's CRC.
  const attachment = Buffer.from(text(expected.attachments[0].data_hex), "hex");
  const attachmentCorrupted = Buffer.from(bytes);
  attachmentCorrupted[bytes.indexOf(attachment) + 3] ^= 0x01;
  control("a flipped attachment byte, indexed reader",
    await problemsOf(() => readIndexed(attachmentCorrupted, expected)));
}

// ---- 2. @mcap/core's logs read by Tidal

async function writeWithMcapCore(compression) {
  const buffer = new TempBuffer();
  const writer = new McapWriter({
    writable: buffer,
    chunkSize: 300,
    compressChunk: compression === "zstd"
      ? (data) => ({ compression: "zstd", compressedData: zstd.compress(data, 3) })
      : undefined,
  });
  await writer.start({ profile: "x-test", library: "@mcap/core" });
  const schema = await writer.registerSchema({ name: "test/Raw", encoding: "jsonschema", data: new TextEncoder().encode("{}") });
  const channels = [
    { topic: "/a", id: await writer.registerChannel({ topic: "/a", schemaId: schema, messageEncoding: "json", metadata: new Map([["k", "v"]]) }) },
    { topic: "/b", id: await writer.registerChannel({ topic: "/b", schemaId: 0, messageEncoding: "json", metadata: new Map() }) },
  ];
  const messages = [];
  for (let i = 0; i < 60; i++) {
    const channel = channels[i % 3 === 0 ? 1 : 0];
    const data = new TextEncoder().encode(JSON.stringify({ i, text: "x".repeat(i % 17) }));
    const message = { channelId: channel.id, sequence: i, logTime: 1000n + BigInt(i) * 10n, publishTime: 999n + BigInt(i) * 10n, data };
    await writer.addMessage(message);
    messages.push({ topic: channel.topic, sequence: i, log_time: String(message.logTime), publish_time: String(message.publishTime), data_hex: hex(data) });
    if (i === 20) await writer.addAttachment({ name: "notes.txt", mediaType: "text/plain", logTime: 1205n, createTime: 7n, data: new TextEncoder().encode("recorded by @mcap/core") });
    if (i === 40) await writer.addMetadata({ name: "run", metadata: new Map([["operator", "test"], ["site", "lab"]]) });
  }
  await writer.addAttachment({ name: "empty.bin", mediaType: "application/octet-stream", logTime: 2000n, createTime: 0n, data: new Uint8Array() });
  await writer.addMetadata({ name: "empty", metadata: new Map() });
  await writer.end();
  const attachments = [
    { name: "notes.txt", media_type: "text/plain", log_time: "1205", create_time: "7", data_hex: hex(new TextEncoder().encode("recorded by @mcap/core")) },
    { name: "empty.bin", media_type: "application/octet-stream", log_time: "2000", create_time: "0", data_hex: "" },
  ];
  const metadata = [{ name: "run", metadata: { operator: "test", site: "lab" } }, { name: "empty", metadata: {} }];
  return { bytes: Buffer.from(buffer.get()), expected: { messages, attachments, metadata } };
}

function readWithTidal(file, expected) {
  const result = run("read-log", file);
  if (!result.ok) return [`Tidal's reader failed: ${result.stderr}`];
  const got = JSON.parse(result.stdout);
  const problems = [];
  if (!got.used_summary) problems.push("Tidal's reader scanned the file instead of using its summary");
  const messages = got.messages.map(({ schema, ...m }) => m);
  for (let i = 0; i < Math.max(messages.length, expected.messages.length); i++) {
    if (JSON.stringify(messages[i]) !== JSON.stringify(expected.messages[i]))
      problems.push(`message ${i}: ${JSON.stringify(messages[i])}, expected ${JSON.stringify(expected.messages[i])}`);
  }
  if (JSON.stringify(got.attachments) !== JSON.stringify(expected.attachments))
    problems.push(`attachments ${JSON.stringify(got.attachments)}, expected ${JSON.stringify(expected.attachments)}`);
  if (JSON.stringify(got.metadata) !== JSON.stringify(expected.metadata))
    problems.push(`metadata ${JSON.stringify(got.metadata)}, expected ${JSON.stringify(expected.metadata)}`);
  return problems;
}

for (const compression of ["none", "zstd"]) {
  const { bytes, expected } = await writeWithMcapCore(compression);
  const file = path.join(workDir, `mcap-core-${compression}.mcap`);
  fs.writeFileSync(file, bytes);
  report(`Tidal's reader, @mcap/core ${compression} log with attachments and metadata, ${expected.messages.length} messages`,
    readWithTidal(file, expected));
  if (compression === "none") {
    const corrupted = Buffer.from(bytes);
    const at = bytes.indexOf(Buffer.from(expected.messages[30].data_hex, "hex")) + 2;
    corrupted[at] ^= 0x01;
    const bad = path.join(workDir, "mcap-core-corrupted.mcap");
    fs.writeFileSync(bad, corrupted);
    control("a flipped message byte in an @mcap/core log, Tidal's reader", readWithTidal(bad, expected));
    // The same byte with the chunk's CRC set to 0 ("not available"): Tidal reads the file,
    // and only the comparison of the messages can see the change.
    const reader = await McapIndexedReader.Initialize({ readable: readable(bytes), decompressHandlers });
    const chunk = reader.chunkIndexes.find(
      (c) => c.chunkStartOffset < at && at < c.chunkStartOffset + c.chunkLength);
    corrupted.writeUInt32LE(0, Number(chunk.chunkStartOffset) + 1 + 8 + 8 + 8 + 8);
    fs.writeFileSync(bad, corrupted);
    control("a flipped message byte without its chunk CRC, Tidal's messages", readWithTidal(bad, expected));
  }
}

process.exit(failed === 0 ? 0 : 1);
