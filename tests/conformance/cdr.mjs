// CDR conformance: for every vector that cdr_vectors prints, the schema text must parse as
// ROS 2 .msg (@foxglove/rosmsg, as Foxglove reads MCAP schemas), MessageWriter must encode
// our JSON value to exactly our CDR bytes, and MessageReader must decode our bytes back to
// the value. Usage: node cdr.mjs path/to/cdr_vectors
import { execFileSync } from "node:child_process";
import { parse } from "@foxglove/rosmsg";
import { MessageReader, MessageWriter } from "@foxglove/rosmsg2-serialization";

// JSON numbers keep their text, so 64-bit integers reach BigInt without passing through a
// double (JSON.parse would round 18446744073709551615).
class NumberText {
  constructor(text) {
    this.text = text;
  }
}

function parseLossless(text) {
  let at = 0;
  const fail = (what) => {
    throw new Error(`bad JSON at ${at}: ${what}`);
  };
  const skipSpace = () => {
    while (/\s/.test(text[at] ?? "")) at++;
  };
  const value = () => {
    skipSpace();
    const c = text[at];
    if (c === "{") {
      const object = {};
      at++;
      skipSpace();
      if (text[at] === "}") return at++, object;
      for (;;) {
        skipSpace();
        const key = string();
        skipSpace();
        if (text[at++] !== ":") fail("expected ':'");
        object[key] = value();
        skipSpace();
        const next = text[at++];
        if (next === "}") return object;
        if (next !== ",") fail("expected ',' or '}'");
      }
    }
    if (c === "[") {
      const array = [];
      at++;
      skipSpace();
      if (text[at] === "]") return at++, array;
      for (;;) {
        array.push(value());
        skipSpace();
        const next = text[at++];
        if (next === "]") return array;
        if (next !== ",") fail("expected ',' or ']'");
      }
    }
    if (c === '"') return string();
    for (const [word, result] of [["true", true], ["false", false], ["null", null]]) {
      if (text.startsWith(word, at)) return (at += word.length), result;
    }
    const number = /^-?\d+(\.\d+)?([eE][+-]?\d+)?/.exec(text.slice(at, at + 64));
    if (!number) fail("unexpected character");
    at += number[0].length;
    return new NumberText(number[0]);
  };
  const string = () => {
    const match = /^"(?:[^"\\]|\\.)*"/s.exec(text.slice(at));
    if (!match) fail("expected a string");
    at += match[0].length;
    return JSON.parse(match[0]);
  };
  const result = value();
  skipSpace();
  if (at !== text.length) fail("trailing characters");
  return result;
}

// The JavaScript value MessageWriter takes for our JSON value of a field of `type`.
function toJs(type, json, definitions) {
  if (Array.isArray(json)) return json.map((element) => toJs(type, element, definitions));
  if (json instanceof NumberText) {
    return type === "int64" || type === "uint64" ? BigInt(json.text) : Number(json.text);
  }
  const nested = definitions.get(type);
  if (nested === undefined) return json; // bool, string
  const out = {};
  for (const field of nested) {
    if (field.isConstant === true) continue;
    if (!(field.name in json)) throw new Error(`our JSON lacks field ${field.name}`);
    out[field.name] = toJs(field.type, json[field.name], definitions);
  }
  const extra = Object.keys(json).filter((key) => !nested.some((f) => f.name === key));
  if (extra.length > 0) throw new Error(`our JSON has fields the schema lacks: ${extra}`);
  return out;
}

// Differences between what MessageReader decoded and the expected value, as paths.
function differences(actual, expected, path, out) {
  if (ArrayBuffer.isView(actual)) actual = Array.from(actual);
  if (Array.isArray(expected)) {
    if (!Array.isArray(actual) || actual.length !== expected.length) {
      out.push(`${path}: length ${actual?.length} != ${expected.length}`);
      return;
    }
    expected.forEach((e, i) => differences(actual[i], e, `${path}[${i}]`, out));
  } else if (expected !== null && typeof expected === "object") {
    for (const key of Object.keys(expected)) {
      differences(actual?.[key], expected[key], `${path}.${key}`, out);
    }
  } else if (!Object.is(actual, expected)) {
    out.push(`${path}: decoded ${String(actual)}, expected ${String(expected)}`);
  }
}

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
