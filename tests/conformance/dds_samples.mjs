// Samples a plain Cyclone DDS reader took from tidal-bridge (tests/integration/bridge_hosts.cpp
// writes them, one JSON line each: type, schema_text, cdr_hex as received, value as Cyclone's
// own IDL decoder read it): @foxglove/rosmsg2-serialization must decode the bytes to that value
// and encode that value to the same bytes (RTPS may have padded them with up to 3 zeros).
// Usage: node dds_samples.mjs SAMPLES.jsonl
import { readFileSync } from "node:fs";
import { parse } from "@foxglove/rosmsg";
import { MessageReader, MessageWriter } from "@foxglove/rosmsg2-serialization";

import { differences, parseLossless, toJs } from "./values.mjs";

const file = process.argv[2];
if (!file) {
  console.error("usage: node dds_samples.mjs SAMPLES.jsonl");
  process.exit(2);
}
const lines = readFileSync(file, "utf8")
  .split("\n")
  .filter((line) => line.length > 0);

let failed = 0;
for (const [index, line] of lines.entries()) {
  const sample = parseLossless(line);
  const problems = [];
  try {
    const definitions = parse(sample.schema_text, { ros2: true });
    const byName = new Map(definitions.map((d) => [d.name ?? "", d.definitions]));
    const expected = toJs("", sample.value, byName);
    const received = Buffer.from(sample.cdr_hex, "hex");
    const decoded = new MessageReader(definitions).readMessage(received);
    differences(decoded, expected, "", problems);
    const written = Buffer.from(new MessageWriter(definitions).writeMessage(expected));
    const padding = received.subarray(written.length);
    if (!received.subarray(0, written.length).equals(written)) {
      problems.push("MessageWriter's bytes of the value differ from the bytes received");
    } else if (padding.length > 3 || padding.some((byte) => byte !== 0)) {
      problems.push(`the bytes received end in ${padding.length} bytes that are no padding`);
    }
  } catch (error) {
    problems.push(`threw ${error.message ?? error}`);
  }
  if (problems.length > 0) {
    failed++;
    if (failed <= 5) console.error(`FAIL line ${index + 1}\n  ${problems.slice(0, 10).join("\n  ")}`);
  }
}
if (lines.length === 0) {
  console.error(`${file} holds no samples`);
  process.exit(1);
}
console.log(`dds samples: ${lines.length - failed} of ${lines.length} decoded and re-encoded`);
process.exit(failed === 0 ? 0 : 1);
