// What the recovery tests share (mcap_recover.mjs, recorder_killed.mjs): running a program,
// reporting checks, reading a log with @mcap/core, and checking `tidal log check` and
// `tidal log recover` on a cut log.
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import { spawnSync } from "node:child_process";
import fs from "node:fs";

const decompressHandlers = await loadDecompressHandlers();

export function run(program, ...args) {
  const result = spawnSync(program, args, { maxBuffer: 1 << 28, encoding: "utf8" });
  if (result.error) throw result.error;
  return { status: result.status, stdout: result.stdout, stderr: result.stderr.trim() };
}

// Prints "ok" or "FAIL" per check; failed() counts the failures, for the exit code.
export class Checks {
  failures = 0;
  report(what, problems) {
    if (problems.length === 0) {
      console.log(`ok   ${what}`);
    } else {
      this.failures++;
      console.error(`FAIL ${what}\n  ${problems.slice(0, 12).join("\n  ")}`);
    }
  }
  // A control: the check must find a problem in the corrupted file.
  control(what, problems) {
    if (problems.length > 0) {
      console.log(`ok   control: ${what}: ${problems[0].slice(0, 150)}`);
    } else {
      this.failures++;
      console.error(`FAIL control: ${what}: the check found nothing wrong`);
    }
  }
}

export const key = (m) => `${m.topic} ${m.sequence} ${m.log_time}`;

// The messages @mcap/core reads from `bytes`, indexed and streamed, CRCs validated, as keys
// in log-time order; or the problems.
export async function readWithMcapCore(bytes) {
  const problems = [];
  const indexed = [];
  try {
    const reader = await McapIndexedReader.Initialize({
      readable: { size: async () => BigInt(bytes.length), read: async (o, s) => bytes.subarray(Number(o), Number(o + s)) },
      decompressHandlers,
    });
    for await (const m of reader.readMessages({ validateCrcs: true }))
      indexed.push(key({ topic: reader.channelsById.get(m.channelId).topic, sequence: m.sequence, log_time: String(m.logTime) }));
  } catch (error) {
    problems.push(`indexed reader: ${error.message}`);
  }
  const streamed = [];
  try {
    const reader = new McapStreamReader({ validateCrcs: true, decompressHandlers });
    reader.append(bytes);
    const topics = new Map();
    const messages = [];
    for (let record; (record = reader.nextRecord()); ) {
      if (record.type === "Channel") topics.set(record.id, record.topic);
      if (record.type === "Message") messages.push(record);
    }
    if (!reader.done()) problems.push("stream reader: did not reach the end of the file");
    messages.sort((a, b) => (a.logTime < b.logTime ? -1 : a.logTime > b.logTime ? 1 : 0));
    for (const m of messages) streamed.push(key({ topic: topics.get(m.channelId), sequence: m.sequence, log_time: String(m.logTime) }));
  } catch (error) {
    problems.push(`stream reader: ${error.message}`);
  }
  if (problems.length === 0 && indexed.join("\n") !== streamed.join("\n"))
    problems.push("the indexed and the stream reader read different messages");
  return { problems, messages: indexed };
}

// `tidal log check` refuses `cut`, `tidal log recover` rebuilds it, check and @mcap/core
// accept the result, which holds exactly the keys `expected`. Returns the problems, recover's
// report and the recovered file.
export async function recoverAndCompare(tidal, cut, expected) {
  const problems = [];
  const refused = run(tidal, "log", "check", cut);
  if (refused.status !== 1) problems.push(`tidal log check ${cut}: exit ${refused.status}, expected 1`);
  if (!refused.stderr.startsWith(`tidal: ${cut}: `) || refused.stderr.includes("\n"))
    problems.push(`tidal log check ${cut}: says ${JSON.stringify(refused.stderr)}, not one line naming the file`);
  const out = cut.replace(/\.mcap$/, "-recovered.mcap");
  const recovered = run(tidal, "log", "recover", cut, out, "--force", "--json");
  if (recovered.status !== 0) return { problems: [...problems, `tidal log recover: exit ${recovered.status}: ${recovered.stderr}`] };
  const rebuilt = JSON.parse(recovered.stdout);
  const checked = run(tidal, "log", "check", out);
  if (checked.status !== 0) problems.push(`tidal log check of the recovered log: exit ${checked.status}: ${checked.stderr}`);
  const read = await readWithMcapCore(fs.readFileSync(out));
  problems.push(...read.problems);
  if (read.problems.length === 0 && read.messages.join("\n") !== expected.join("\n"))
    problems.push(`recovered ${read.messages.length} messages, the whole chunks hold ${expected.length}`);
  if (rebuilt.kept_messages !== expected.length) problems.push(`the report says ${rebuilt.kept_messages} messages kept`);
  return { problems, rebuilt, out };
}
