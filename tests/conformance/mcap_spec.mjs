// The MCAP specification's conformance variants (mcap/, 416 of them) against Tidal's
// writer and readers. For each variant:
//   1. the reference file is built from its records and features with @mcap/core's
//      McapRecordBuilder and McapChunkBuilder, in the layout of the specification's suite,
//      and @mcap/core's stream reader must return exactly the variant's records from it
//      (offsets and CRCs included: so it is the suite's file, byte for byte);
//   2. Tidal's writer, given the same records and features, must write the same bytes;
//   3. Tidal's stream reader must return exactly the variant's records from the reference;
//   4. Tidal's indexed reader must give its schemas, channels, messages (in log-time order),
//      attachments, metadata and statistics.
// Then each check is shown to fail on a corrupted byte.
// Usage: node mcap_spec.mjs path/to/mcap_conformance DATA_DIR WORK_DIR
import { McapChunkBuilder, McapRecordBuilder, McapStreamReader, Opcode } from "@mcap/core";
import { spawnSync } from "node:child_process";
import fs from "node:fs";
import path from "node:path";

const [helper, dataDir, workDir] = process.argv.slice(2);
if (!helper || !dataDir || !workDir) {
  console.error("usage: node mcap_spec.mjs path/to/mcap_conformance DATA_DIR WORK_DIR");
  process.exit(2);
}

// CRC-32 (IEEE), as zlib and MCAP compute it.
const crcTable = Array.from({ length: 256 }, (_, n) => {
  let c = n;
  for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
  return c >>> 0;
});
function crc32(bytes, crc = 0) {
  crc = ~crc >>> 0;
  for (const b of bytes) crc = crcTable[(crc ^ b) & 0xff] ^ (crc >>> 8);
  return ~crc >>> 0;
}

// ---- the variants' JSON and @mcap/core's records

const snake = (name) => name.replace(/[A-Z]/g, (c) => "_" + c.toLowerCase());
const camel = (name) => name.replace(/_([a-z])/g, (_, c) => c.toUpperCase());

// A typed @mcap/core record as the variants write it: fields sorted, values as strings.
function toVariantJson(record) {
  const fields = Object.entries(record)
    .filter(([key]) => key !== "type")
    .map(([key, value]) => [snake(key), variantValue(value)])
    .sort(([a], [b]) => (a < b ? -1 : 1));
  return { type: record.type, fields };
}
function variantValue(value) {
  if (typeof value === "bigint" || typeof value === "number") return String(value);
  if (value instanceof Uint8Array) return Array.from(value, String);
  if (value instanceof Map) {
    return Object.fromEntries(Array.from(value, ([k, v]) => [String(k), String(v)]));
  }
  return value;
}

const NUMBER_FIELDS = new Set(["id", "schemaId", "channelId", "sequence"]);
// A variant's record as the typed record @mcap/core's builders take.
function fromVariantJson(record) {
  const out = { type: record.type };
  for (const [name, value] of record.fields) {
    const key = camel(name);
    if (Array.isArray(value)) out[key] = new Uint8Array(value.map(Number));
    else if (typeof value === "object") out[key] = new Map(Object.entries(value));
    else if (NUMBER_FIELDS.has(key)) out[key] = Number(value);
    else if (/time$/i.test(key)) out[key] = BigInt(value);
    else out[key] = value;
  }
  return out;
}

// JSON with object keys sorted, so equal values print equal.
function canonical(value) {
  return JSON.stringify(value, (_, v) =>
    v && typeof v === "object" && !Array.isArray(v)
      ? Object.fromEntries(Object.entries(v).sort(([a], [b]) => (a < b ? -1 : 1)))
      : v,
  );
}

// ---- the reference file, laid out as the specification's suite lays out its variants:
// data records in order (in one uncompressed chunk with "ch"; attachments and metadata stay
// outside it, so they come first), Data End, then the summary groups in the order schemas,
// channels, statistics, metadata indexes, attachment indexes, chunk indexes, then a Summary
// Offset per group, the Footer and the magic.
function buildReference(records, features) {
  const has = (feature) => features.has(feature);
  const file = new McapRecordBuilder({ padRecords: has("pad") });
  file.writeMagic();
  const header = fromVariantJson(records[0]);
  file.writeHeader({ profile: header.profile, library: header.library });
  const chunk = has("ch") ? new McapChunkBuilder({ useMessageIndex: has("mx") }) : undefined;
  const data = records.slice(1, records.findIndex((r) => r.type === "DataEnd")).map(fromVariantJson);
  const stats = {
    messageCount: 0n, schemaCount: 0, channelCount: 0, attachmentCount: 0, metadataCount: 0,
    chunkCount: chunk ? 1 : 0, messageStartTime: undefined, messageEndTime: undefined,
    channelMessageCounts: new Map(),
  };
  const attachmentIndexes = [];
  const metadataIndexes = [];
  for (const record of data) {
    if (record.type === "Schema") {
      stats.schemaCount++;
      chunk ? chunk.addSchema(record) : file.writeSchema(record);
    } else if (record.type === "Channel") {
      stats.channelCount++;
      chunk ? chunk.addChannel(record) : file.writeChannel(record);
    } else if (record.type === "Message") {
      stats.messageCount++;
      const count = stats.channelMessageCounts.get(record.channelId) ?? 0n;
      stats.channelMessageCounts.set(record.channelId, count + 1n);
      const t = record.logTime;
      if (stats.messageStartTime === undefined || t < stats.messageStartTime) stats.messageStartTime = t;
      if (stats.messageEndTime === undefined || t > stats.messageEndTime) stats.messageEndTime = t;
      chunk ? chunk.addMessage(record) : file.writeMessage(record);
    } else if (record.type === "Attachment") {
      stats.attachmentCount++;
      const offset = BigInt(file.length);
      const length = file.writeAttachment(record);
      const { name, mediaType, logTime, createTime } = record;
      const dataSize = BigInt(record.data.byteLength);
      if (has("ax")) attachmentIndexes.push({ offset, length, name, mediaType, logTime, createTime, dataSize });
    } else if (record.type === "Metadata") {
      stats.metadataCount++;
      const offset = BigInt(file.length);
      const length = file.writeMetadata(record);
      if (has("mdx")) metadataIndexes.push({ offset, length, name: record.name });
    }
  }
  const chunkIndexes = [];
  if (chunk) {
    const chunkStartOffset = BigInt(file.length);
    const size = BigInt(chunk.buffer.byteLength);
    const times = { messageStartTime: chunk.messageStartTime, messageEndTime: chunk.messageEndTime };
    const chunkLength = file.writeChunk({
      ...times, compression: "", uncompressedSize: size, uncompressedCrc: crc32(chunk.buffer),
      records: chunk.buffer,
    });
    const messageIndexOffsets = new Map();
    let messageIndexLength = 0n;
    for (const index of chunk.indices) {
      messageIndexOffsets.set(index.channelId, BigInt(file.length));
      messageIndexLength += file.writeMessageIndex(index);
    }
    if (has("chx")) {
      chunkIndexes.push({
        ...times, chunkStartOffset, chunkLength, messageIndexOffsets, messageIndexLength,
        compression: "", compressedSize: size, uncompressedSize: size,
      });
    }
  }
  file.writeDataEnd({ dataSectionCrc: crc32(file.buffer) });

  const summaryStart = BigInt(file.length);
  const groups = [];
  const group = (opcode, write) => {
    const start = BigInt(file.length);
    write();
    const length = BigInt(file.length) - start;
    if (length > 0n) groups.push({ groupOpcode: opcode, groupStart: start, groupLength: length });
  };
  group(Opcode.SCHEMA, () => has("rsh") && data.filter((r) => r.type === "Schema").forEach((r) => file.writeSchema(r)));
  group(Opcode.CHANNEL, () => has("rch") && data.filter((r) => r.type === "Channel").forEach((r) => file.writeChannel(r)));
  group(Opcode.STATISTICS, () => has("st") && file.writeStatistics({
    ...stats, messageStartTime: stats.messageStartTime ?? 0n, messageEndTime: stats.messageEndTime ?? 0n,
  }));
  group(Opcode.METADATA_INDEX, () => metadataIndexes.forEach((r) => file.writeMetadataIndex(r)));
  group(Opcode.ATTACHMENT_INDEX, () => attachmentIndexes.forEach((r) => file.writeAttachmentIndex(r)));
  group(Opcode.CHUNK_INDEX, () => chunkIndexes.forEach((r) => file.writeChunkIndex(r)));
  const hasSummary = BigInt(file.length) !== summaryStart;
  const summaryOffsetStart = has("sum") && groups.length > 0 ? BigInt(file.length) : 0n;
  if (summaryOffsetStart !== 0n) groups.forEach((g) => file.writeSummaryOffset(g));

  // The summary CRC covers the summary and the Footer up to the CRC itself.
  const footer = new DataView(new ArrayBuffer(1 + 8 + 8 + 8));
  footer.setUint8(0, Opcode.FOOTER);
  footer.setBigUint64(1, 20n, true);
  footer.setBigUint64(9, hasSummary ? summaryStart : 0n, true);
  footer.setBigUint64(17, summaryOffsetStart, true);
  const summaryCrc = crc32(new Uint8Array(footer.buffer), crc32(file.buffer.subarray(Number(summaryStart))));
  file.writeFooter({ summaryStart: hasSummary ? summaryStart : 0n, summaryOffsetStart, summaryCrc });
  file.writeMagic();
  return Buffer.from(file.buffer);
}

function streamedRecords(bytes) {
  const reader = new McapStreamReader({ validateCrcs: true });
  reader.append(bytes);
  const records = [];
  for (let record; (record = reader.nextRecord()); ) {
    if (record.type !== "MessageIndex" && record.type !== "Chunk") records.push(toVariantJson(record));
  }
  if (!reader.done()) throw new Error("@mcap/core's stream reader did not reach the end");
  return records;
}

// ---- Tidal's side

function run(...args) {
  const result = spawnSync(helper, args, { maxBuffer: 1 << 28, encoding: "utf8" });
  if (result.error) throw result.error;
  return { ok: result.status === 0, stdout: result.stdout, stderr: result.stderr.trim() };
}

// Many commands through one process (`mcap_conformance batch`).
function runBatch(commands) {
  const input = commands.map((args) => JSON.stringify(args)).join("\n") + "\n";
  const result = spawnSync(helper, ["batch"], { input, maxBuffer: 1 << 30, encoding: "utf8" });
  if (result.error) throw result.error;
  if (result.status !== 0) throw new Error(`mcap_conformance batch failed: ${result.stderr}`);
  const lines = result.stdout.split("\n").filter((line) => line.length > 0);
  if (lines.length !== commands.length) throw new Error(`batch gave ${lines.length} answers to ${commands.length} commands`);
  return lines.map((line) => {
    const { status, stdout, stderr } = JSON.parse(line);
    return { ok: status === 0, stdout, stderr };
  });
}

function firstDifference(a, b) {
  const n = Math.min(a.length, b.length);
  for (let i = 0; i < n; i++) if (a[i] !== b[i]) return i;
  return a.length === b.length ? -1 : n;
}

function checkWriter(result, out, reference) {
  if (!result.ok) return `Tidal's writer failed: ${result.stderr}`;
  const written = fs.readFileSync(out);
  const at = firstDifference(written, reference);
  if (at < 0) return null;
  return `Tidal's writer wrote ${written.length} bytes, the reference has ${reference.length}; ` +
    `first difference at byte ${at}: ${written.subarray(at, at + 12).toString("hex")} vs ` +
    `${reference.subarray(at, at + 12).toString("hex")}`;
}

function checkStreamReader(result, expected) {
  if (!result.ok) return `Tidal's stream reader failed: ${result.stderr}`;
  const got = JSON.parse(result.stdout).records;
  for (let i = 0; i < Math.max(got.length, expected.length); i++) {
    if (canonical(got[i]) !== canonical(expected[i]))
      return `Tidal's stream reader, record ${i}: got ${canonical(got[i])}, expected ${canonical(expected[i])}`;
  }
  return null;
}

// What an indexed reader must give: the data section's records, messages in log-time order
// (file order among equal times), statistics where the file has them.
function indexedExpectation(expected) {
  const data = expected.slice(0, expected.findIndex((r) => r.type === "DataEnd"));
  const field = (record, name) => record.fields.find(([n]) => n === name)[1];
  const byId = (type) => {
    const seen = new Map();
    for (const r of data.filter((r) => r.type === type)) seen.set(Number(field(r, "id")), r);
    return Array.from(seen).sort(([a], [b]) => a - b).map(([, r]) => r);
  };
  const messages = data
    .filter((r) => r.type === "Message")
    .map((r, i) => ({ r, i }))
    .sort((a, b) => {
      const ta = BigInt(field(a.r, "log_time"));
      const tb = BigInt(field(b.r, "log_time"));
      return ta < tb ? -1 : ta > tb ? 1 : a.i - b.i;
    })
    .map(({ r }) => r);
  return {
    header: expected[0],
    schemas: byId("Schema"),
    channels: byId("Channel"),
    messages,
    attachments: data.filter((r) => r.type === "Attachment"),
    metadata: data.filter((r) => r.type === "Metadata"),
    statistics: expected.find((r) => r.type === "Statistics"),
  };
}

function checkIndexedReader(result, expected) {
  if (!result.ok) return `Tidal's indexed reader failed: ${result.stderr}`;
  const got = JSON.parse(result.stdout);
  const want = indexedExpectation(expected);
  for (const key of ["header", "schemas", "channels", "messages", "attachments", "metadata"]) {
    if (canonical(got[key]) !== canonical(want[key]))
      return `Tidal's indexed reader, ${key}: got ${canonical(got[key])}, expected ${canonical(want[key])}`;
  }
  if (want.statistics && canonical(got.statistics) !== canonical(want.statistics))
    return `Tidal's indexed reader, statistics: got ${canonical(got.statistics)}, expected ${canonical(want.statistics)}`;
  return null;
}

// ---- every variant

const variants = [];
for (const base of fs.readdirSync(dataDir).sort()) {
  const folder = path.join(dataDir, base);
  if (!fs.statSync(folder).isDirectory()) continue;
  for (const name of fs.readdirSync(folder).sort()) {
    if (name.endsWith(".json")) variants.push(path.join(folder, name));
  }
}
fs.mkdirSync(workDir, { recursive: true });

const counts = { reference: 0, writer: 0, stream: 0, indexed: 0 };
const failures = [];
const references = new Map();
const cases = [];
for (const variantFile of variants) {
  const name = path.basename(variantFile, ".json");
  const variant = JSON.parse(fs.readFileSync(variantFile, "utf8"));
  const expected = variant.records;
  const features = new Set(variant.meta.variant.features);
  const reference = buildReference(expected, features);
  const referenceFile = path.join(workDir, `${name}.reference.mcap`);
  const tidalFile = path.join(workDir, `${name}.tidal.mcap`);
  fs.writeFileSync(referenceFile, reference);
  references.set(name, { referenceFile, expected, variantFile, reference });
  const referenceOk = canonical(streamedRecords(reference)) === canonical(expected);
  cases.push({ name, expected, reference, referenceOk, referenceFile, tidalFile, variantFile });
}
const results = runBatch(cases.flatMap((c) => [
  ["write-variant", c.variantFile, c.tidalFile],
  ["read-stream", c.referenceFile],
  ["read-indexed", c.referenceFile],
]));
cases.forEach((c, i) => {
  const problems = [];
  if (c.referenceOk) counts.reference++;
  else problems.push("the reference built with @mcap/core differs from the variant's records");
  const checks = {
    writer: checkWriter(results[3 * i], c.tidalFile, c.reference),
    stream: checkStreamReader(results[3 * i + 1], c.expected),
    indexed: checkIndexedReader(results[3 * i + 2], c.expected),
  };
  for (const [check, problem] of Object.entries(checks)) {
    if (problem === null) counts[check]++;
    else problems.push(problem);
  }
  if (problems.length > 0) failures.push(`FAIL ${c.name}\n  ${problems.join("\n  ")}`);
});
for (const failure of failures.slice(0, 20)) console.error(failure);

// ---- each check fails on a corrupted byte

const controls = [];
function control(what, check) {
  const problem = check();
  controls.push(problem === null ? `control did NOT fail: ${what}` : null);
  if (problem === null) console.error(`FAIL control: ${what} was not caught`);
  else console.log(`control ok: ${what}: ${problem.split("\n")[0].slice(0, 160)}`);
}
{
  // A message byte in a chunked variant: the chunk CRC must catch it in both readers.
  const { referenceFile, expected, variantFile } = references.get("TenMessages-ch-chx-mx-pad-rch-rsh-st-sum");
  const bytes = fs.readFileSync(referenceFile);
  const message = Buffer.from([1, 2, 3]);
  const at = bytes.indexOf(message);
  const corrupted = Buffer.from(bytes);
  corrupted[at + 1] ^= 0x40;
  const file = path.join(workDir, "corrupted-chunk.mcap");
  fs.writeFileSync(file, corrupted);
  control("a flipped message byte in a chunk (stream reader)", () =>
    checkStreamReader(run("read-stream", file), expected));
  control("a flipped message byte in a chunk (indexed reader)", () =>
    checkIndexedReader(run("read-indexed", file), expected));
  const out = path.join(workDir, "control.tidal.mcap");
  control("Tidal's bytes compared with a reference one byte off", () =>
    checkWriter(run("write-variant", variantFile, out), out, corrupted));
}
{
  // The same byte outside chunks with the data section CRC recomputed: the file is valid,
  // so only the comparison of the records can see that the message changed.
  const { referenceFile, expected } = references.get("OneMessage");
  const bytes = Buffer.from(fs.readFileSync(referenceFile));
  const at = bytes.indexOf(Buffer.from([1, 2, 3]));
  bytes[at + 1] ^= 0x40;
  const dataEnd = bytes.lastIndexOf(Buffer.from([Opcode.DATA_END, 4, 0, 0, 0, 0, 0, 0, 0]));
  bytes.writeUInt32LE(crc32(bytes.subarray(0, dataEnd)), dataEnd + 9);
  const file = path.join(workDir, "corrupted-message.mcap");
  fs.writeFileSync(file, bytes);
  control("a changed message with a valid CRC (stream reader's records)", () =>
    checkStreamReader(run("read-stream", file), expected));
  control("a changed message with a valid CRC (indexed reader's messages)", () =>
    checkIndexedReader(run("read-indexed", file), expected));
}

const total = variants.length;
console.log(`mcap spec conformance: ${total} variants`);
console.log(`  reference files rebuilt with @mcap/core, records equal: ${counts.reference}/${total}`);
console.log(`  Tidal's writer, byte-identical to the reference:        ${counts.writer}/${total}`);
console.log(`  Tidal's stream reader, records equal:                  ${counts.stream}/${total}`);
console.log(`  Tidal's indexed reader, schemas/channels/messages/...: ${counts.indexed}/${total}`);
const allPassed = failures.length === 0 && total === 416 && controls.every((c) => c === null);
if (total !== 416) console.error(`expected 416 variants in ${dataDir}, found ${total}`);
process.exit(allPassed ? 0 : 1);
