// CDR conformance: for every vector that cdr_vectors prints, the schema text must parse as
// ROS 2 .msg (@foxglove/rosmsg, as Foxglove reads MCAP schemas), MessageWriter must encode
// our JSON value to exactly our CDR bytes, and MessageReader must decode our bytes back to
// the value. Usage: node cdr.mjs path/to/cdr_vectors
import { execFileSync } from "node:child_process";
import { parse } from "@foxglove/rosmsg";
import { MessageReader, MessageWriter } from "@foxglove/rosmsg2-serialization";

import { differences, parseLossless, toJs } from "./values.mjs";

function fnv1a64(text) {
  let hash = 0xcbf29ce484222325n;
  for (const byte of new TextEncoder().encode(text)) {
    hash ^= BigInt(byte);
    hash = (hash * 0x100000001b3n) & 0xffffffffffffffffn;
  }
  return hash;
}

const hex = (bytes) => Buffer.from(bytes).toString("hex");

const executable = process.argv[2];
if (!executable) {
  console.error("usage: node cdr.mjs path/to/cdr_vectors");
  process.exit(2);
}
const lines = execFileSync(executable, { maxBuffer: 1 << 28 })
  .toString()
  .split("\n")
  .filter((line) => line.length > 0);

let failed = 0;
const types = new Set();
for (const line of lines) {
  const vector = parseLossless(line);
  const name = `${vector.type} seed ${vector.seed.text}`;
  const problems = [];
  try {
    types.add(vector.type);
    if (fnv1a64(vector.schema_text) !== BigInt(vector.schema_hash)) {
      problems.push(`schema_hash ${vector.schema_hash} is not FNV-1a of schema_text`);
    }
    const definitions = parse(vector.schema_text, { ros2: true });
    const byName = new Map(definitions.map((d) => [d.name ?? "", d.definitions]));
    const expected = toJs("", vector.value, byName);

    const written = hex(new MessageWriter(definitions).writeMessage(expected));
    if (written !== vector.cdr_hex) {
      let i = 0;
      while (written[i] === vector.cdr_hex[i]) i++;
      const byte = Math.floor(i / 2);
      problems.push(
        `MessageWriter bytes differ from ours at byte ${byte}:\n` +
          `  ours   ${vector.cdr_hex.slice(2 * byte, 2 * byte + 48)}\n` +
          `  theirs ${written.slice(2 * byte, 2 * byte + 48)}`,
      );
    }
    const reader = new MessageReader(definitions);
    const decoded = reader.readMessage(Buffer.from(vector.cdr_hex, "hex"));
    if (reader.lastReadHadTrailingBytes()) problems.push("MessageReader left bytes unread");
    differences(decoded, expected, "", problems);
  } catch (error) {
    problems.push(`threw ${error.message ?? error}`);
  }
  if (problems.length > 0) {
    failed++;
    console.error(`FAIL ${name}\n  ${problems.slice(0, 10).join("\n  ")}`);
  }
}
if (lines.length === 0) {
  console.error("cdr_vectors printed no vectors");
  process.exit(1);
}
console.log(`cdr conformance: ${types.size} types, ${lines.length} vectors`);
console.log(`${lines.length - failed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
