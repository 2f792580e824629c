// Values shared by the conformance scripts: JSON parsed without losing 64-bit integers, our
// JSON message values turned into what @foxglove/rosmsg2-serialization reads and writes, and
// the differences between a decoded message and the value expected.

// JSON numbers keep their text, so 64-bit integers reach BigInt without passing through a
// double (JSON.parse would round 18446744073709551615).
export class NumberText {
  constructor(text) {
    this.text = text;
  }
}

export function parseLossless(text) {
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
export function toJs(type, json, definitions) {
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
export function differences(actual, expected, path, out) {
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
