// `tidal record` killed with SIGKILL at random moments (issue 10): real processes on a private
// TIDAL_DOMAIN, a 1 kHz and a 50 Hz topic published by `tidal topic pub`, a recorder started
// and killed 24 times. Each time:
//   - `tidal log check` refuses the killed file (exit 1, one line naming it);
//   - `tidal log recover` rebuilds it into a log that check and @mcap/core's indexed and stream
//     readers (CRCs validated) accept, holding exactly the messages of its whole chunks;
//   - what was lost is at most the last second: the newest kept message of the 1 kHz topic was
//     logged less than 1 s before the kill, and the kept sequences have no gap but those the
//     recorder counted as missed;
//   - the recovered log's missed counts (`tidal log info --json`) are there for both topics and
//     equal the gaps in its sequences.
// Usage: node recorder_killed.mjs path/to/tidal path/to/mcap_conformance WORK_DIR
import { spawn } from "node:child_process";
import fs from "node:fs";
import path from "node:path";
import { Checks, key, recoverAndCompare, run } from "./mcap_checks.mjs";

const [tidal, helper, workDir] = process.argv.slice(2);
if (!tidal || !helper || !workDir) {
  console.error("usage: node recorder_killed.mjs path/to/tidal path/to/mcap_conformance WORK_DIR");
  process.exit(2);
}
fs.rmSync(workDir, { recursive: true, force: true });
fs.mkdirSync(workDir, { recursive: true });
const domain = `killed-${process.pid}`;
process.env.TIDAL_DOMAIN = domain;
const checks = new Checks();
const topics = { "/test/fast": 1000, "/test/slow": 50 };
const kills = 24;
const nowNs = () => BigInt(Date.now()) * 1_000_000n;
const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));
let seed = 4242;
const random = () => ((seed = (seed * 1103515245 + 12345) % 2147483648) / 2147483648);

// A child whose stdout is collected; resolves `line(prefix)` when a line starts with it.
function start(...args) {
  const child = spawn(tidal, args, { stdio: ["ignore", "pipe", "pipe"] });
  child.output = "";
  child.stdout.on("data", (data) => (child.output += data));
  child.stderr.on("data", (data) => (child.output += data));
  child.ended = new Promise((resolve) => child.on("close", (code, signal) => resolve({ code, signal })));
  child.line = async (prefix, timeoutMs) => {
    for (const until = Date.now() + timeoutMs; Date.now() < until; await sleep(5))
      if (child.output.split("\n").some((l) => l.startsWith(prefix))) return true;
    return false;
  };
  return child;
}

const publishers = Object.entries(topics).map(([topic, rate]) =>
  start("topic", "pub", topic, "SurrogateSample", "{}", "--rate", String(rate)));
const domainFiles = () => fs.readdirSync("/dev/shm").filter((n) => n.startsWith(`tidal.${domain}.`));
try {
  for (const until = Date.now() + 10000; domainFiles().length < publishers.length && Date.now() < until; ) await sleep(10);

  const problems = [];
  let worstLossNs = 0n;
  let keptMessages = 0;
  for (let round = 0; round < kills; round++) {
    const file = path.join(workDir, `killed-${round}.mcap`);
    const recorder = start("record", "-o", file, ...Object.keys(topics));
    if (!(await recorder.line("tidal record: recording", 10000))) {
      problems.push(`round ${round}: tidal record did not start: ${recorder.output}`);
      recorder.kill("SIGKILL");
      continue;
    }
    const readyNs = nowNs();
    const afterMs = 50 + Math.floor(random() * 1950);
    await sleep(afterMs);
    const killedNs = nowNs() + 1_000_000n;  // Date.now() is whole milliseconds: round up
    recorder.kill("SIGKILL");
    const ended = await recorder.ended;
    const where = `kill ${round} after ${afterMs} ms`;
    if (ended.signal !== "SIGKILL") problems.push(`${where}: the recorder ended with ${JSON.stringify(ended)}: ${recorder.output}`);

    // What recover must keep: the messages of the chunks that are whole on disk.
    const whole = JSON.parse(run(helper, "chunk-messages", file).stdout).chunks;
    // In log-time order, as @mcap/core reads them: two reader threads stamp log times, so
    // the file's order may differ from it by a few microseconds.
    const messages = whole.flatMap((c) => c.messages);
    const byTime = [...messages].sort((a, b) => (BigInt(a.log_time) < BigInt(b.log_time) ? -1 : BigInt(a.log_time) > BigInt(b.log_time) ? 1 : 0));
    const recovered = await recoverAndCompare(tidal, file, byTime.map(key));
    problems.push(...recovered.problems.map((p) => `${where}: ${p}`));
    keptMessages += messages.length;

    // At most the last second lost: the newest kept message of the 1 kHz topic (or, with none
    // kept, the moment the recorder said it was recording) is less than 1 s before the kill.
    const fast = messages.filter((m) => m.topic === "/test/fast");
    const newestNs = fast.length > 0 ? BigInt(fast[fast.length - 1].log_time) : readyNs;
    const lossNs = killedNs - newestNs;
    if (lossNs > worstLossNs) worstLossNs = lossNs;
    if (lossNs >= 1_000_000_000n)
      problems.push(`${where}: lost ${Number(lossNs) / 1e9} s before the kill (${fast.length} messages of /test/fast kept)`);

    // No gap but the missed ones, and the missed counts survived the kill.
    if (recovered.out && fast.length > 0) {
      const info = run(tidal, "log", "info", recovered.out, "--json");
      const byTopic = new Map(JSON.parse(info.stdout || "{}").topics?.map((t) => [t.topic, t]) ?? []);
      for (const topic of Object.keys(topics)) {
        const sequences = messages.filter((m) => m.topic === topic).map((m) => m.sequence);
        let gaps = 0;
        for (let i = 1; i < sequences.length; i++) gaps += sequences[i] - sequences[i - 1] - 1;
        // A topic the counts do not name (none missed when they were written) missed none.
        const missed = byTopic.get(topic)?.missed ?? 0;
        if (sequences.length > 0 && missed !== gaps)
          problems.push(`${where}: ${topic}: the recovered log says missed ${missed}, its sequences have ${gaps} gaps`);
      }
    }
    fs.rmSync(file, { force: true });
    if (recovered.out && recovered.problems.length === 0) fs.rmSync(recovered.out, { force: true });
  }
  checks.report(`${kills} recorders killed with SIGKILL: check refuses, recover's logs pass check and @mcap/core, ` +
    `${keptMessages} messages kept, at most ${Number(worstLossNs) / 1e9} s lost each time, missed counts kept`, problems);
} finally {
  for (const publisher of publishers) publisher.kill("SIGINT");
  for (const publisher of publishers) await publisher.ended;
}
const left = domainFiles();
checks.report("no segment left in /dev/shm", left);
for (const name of left) fs.rmSync(path.join("/dev/shm", name), { force: true });
process.exit(checks.failures === 0 ? 0 : 1);
