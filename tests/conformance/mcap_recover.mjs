// `tidal log check` and `tidal log recover` against @mcap/core, on cut logs and on logs of a
// writer killed with SIGKILL:
//   0. every variant of the MCAP specification's conformance suite (mcap/), as Tidal writes it:
//      check accepts it, and recover rebuilds it into a log that check accepts;
//   1. a log of every message type (zstd chunks) cut at every chunk boundary and at random
//      offsets: check refuses each cut file (exit 1, one line naming it); recover writes a log
//      that check accepts and that @mcap/core's indexed and stream readers, CRCs validated,
//      read; it holds exactly the messages of the chunks that were whole before the cut;
//   2. a writer (libs/log, chunks closed after 1 s) killed with SIGKILL at 20 random moments:
//      the same, and the messages lost are at most the last second of those written;
//   3. each check is shown to fail on a corrupted byte.
// Usage: node mcap_recover.mjs path/to/tidal path/to/mcap_conformance WORK_DIR
import { spawn, spawnSync } from "node:child_process";
import fs from "node:fs";
import path from "node:path";
import { Checks, key, readWithMcapCore, recoverAndCompare as recoverWith, run } from "./mcap_checks.mjs";

const [tidal, helper, workDir] = process.argv.slice(2);
if (!tidal || !helper || !workDir) {
  console.error("usage: node mcap_recover.mjs path/to/tidal path/to/mcap_conformance WORK_DIR");
  process.exit(2);
}
fs.rmSync(workDir, { recursive: true, force: true });
fs.mkdirSync(workDir, { recursive: true });
const checks = new Checks();
const report = (what, problems) => checks.report(what, problems);
const control = (what, problems) => checks.control(what, problems);
const recoverAndCompare = (cut, expected) => recoverWith(tidal, cut, expected);

// ---- 0. the specification's variants, checked and recovered by libs/log in one process (the
// cuts and kills below go through the `tidal log` command)

{
  const problems = [];
  const commands = [];
  const specDir = path.join(path.dirname(new URL(import.meta.url).pathname), "mcap");
  for (const folder of fs.readdirSync(specDir).sort()) {
    const inFolder = path.join(specDir, folder);
    if (!fs.statSync(inFolder).isDirectory()) continue;
    for (const name of fs.readdirSync(inFolder).filter((n) => n.endsWith(".json")).sort())
      commands.push(["check-and-recover", path.join(inFolder, name), workDir]);
  }
  const input = commands.map((command) => JSON.stringify(command)).join("\n") + "\n";
  const result = spawnSync(helper, ["batch"], { input, maxBuffer: 1 << 28, encoding: "utf8" });
  if (result.error) throw result.error;
  const answers = result.stdout.split("\n").filter((line) => line.length > 0).map((line) => JSON.parse(line));
  if (result.status !== 0 || answers.length !== commands.length)
    problems.push(`mcap_conformance batch: exit ${result.status}, ${answers.length} answers to ${commands.length} commands: ${result.stderr}`);
  answers.forEach((answer, i) => {
    if (answer.status !== 0) problems.push(`${path.basename(commands[i][1])}: ${answer.stderr}`);
  });
  report(`${commands.length} specification variants: check accepts each, recover rebuilds each into a log check accepts`, problems);
}

// ---- 1. a log cut at each chunk boundary and at random offsets

const logFile = path.join(workDir, "log.mcap");
const written = run(helper, "write-log", logFile, "zstd");
if (written.status !== 0) throw new Error(written.stderr);
const layout = JSON.parse(run(helper, "chunk-messages", logFile).stdout).chunks;
const bytes = fs.readFileSync(logFile);
const wholeBefore = (cut) => layout.filter((c) => c.end <= cut).flatMap((c) => c.messages.map(key));
const cuts = new Set();
for (const chunk of layout) {
  cuts.add(chunk.start);
  cuts.add(chunk.end);
  cuts.add(chunk.end - 1);
}
let seed = 12345;
const random = () => ((seed = (seed * 1103515245 + 12345) % 2147483648) / 2147483648);
while (cuts.size < 3 * layout.length + 40) cuts.add(40 + Math.floor(random() * (bytes.length - 40)));
const cutProblems = [];
for (const cut of [...cuts].sort((a, b) => a - b)) {
  const file = path.join(workDir, `cut-${cut}.mcap`);
  fs.writeFileSync(file, bytes.subarray(0, cut));
  const { problems, out } = await recoverAndCompare(file, wholeBefore(cut));
  cutProblems.push(...problems.map((p) => `cut at ${cut}: ${p}`));
  fs.rmSync(file);
  if (out) fs.rmSync(out, { force: true });
}
report(`${cuts.size} cuts of a ${bytes.length}-byte log of ${layout.length} chunks: check refuses, recover keeps the whole chunks, @mcap/core reads them`, cutProblems);

// ---- 2. a writer killed with SIGKILL at random moments

async function killedWriter(file, afterMs) {
  const child = spawn(helper, ["write-until-killed", file], { stdio: ["ignore", "pipe", "inherit"] });
  let output = "";
  child.stdout.on("data", (data) => (output += data));
  const ended = new Promise((resolve) => child.on("close", resolve));
  await new Promise((resolve) => setTimeout(resolve, afterMs));
  child.kill("SIGKILL");
  await ended;
  // Each line: a message that write() had taken when it was printed.
  return output.split("\n").filter((line) => /^\d+ \d+$/.test(line)).map((line) => {
    const [sequence, logTime] = line.split(" ");
    return { sequence: Number(sequence), log_time: BigInt(logTime) };
  });
}

const kills = 20;
const crashProblems = [];
let lostBytes = 0;
let lostMessages = 0;
let writtenMessages = 0;
let worstSpanNs = 0n;
for (let round = 0; round < kills; round++) {
  const file = path.join(workDir, `killed-${round}.mcap`);
  const afterMs = 100 + Math.floor(random() * 2900);
  const reported = await killedWriter(file, afterMs);
  const bySequence = new Map(reported.map((m) => [m.sequence, m]));
  // What recover must keep: the messages of the chunks that are whole on disk.
  const whole = JSON.parse(run(helper, "chunk-messages", file).stdout).chunks;
  const expected = whole.flatMap((c) => c.messages.map(key));
  const where = `kill ${round} after ${afterMs} ms (${reported.length} messages written)`;
  const { problems, rebuilt, out } = await recoverAndCompare(file, expected);
  crashProblems.push(...problems.map((p) => `${where}: ${p}`));
  // The kept messages are 0, 1, 2, ...; every message written after them is lost, and those
  // are the last second's.
  const kept = whole.flatMap((c) => c.messages.map((m) => m.sequence));
  if (kept.some((sequence, i) => sequence !== i)) crashProblems.push(`${where}: the kept sequences are not 0, 1, 2, ...`);
  const firstLost = bySequence.get(kept.length);
  for (const m of reported) {
    if (m.sequence < kept.length) continue;
    const span = m.log_time - firstLost.log_time;
    if (span > worstSpanNs) worstSpanNs = span;
    if (span >= 1_000_000_000n)
      crashProblems.push(`${where}: message ${m.sequence} was lost ${Number(span) / 1e9} s after the first lost one`);
  }
  if (rebuilt) {
    lostBytes += rebuilt.lost_bytes;
    lostMessages += reported.length - Math.min(kept.length, reported.length);
    writtenMessages += reported.length;
  }
  fs.rmSync(file, { force: true });
  if (out && problems.length === 0) fs.rmSync(out, { force: true });
}
report(`${kills} writers killed with SIGKILL: check refuses, recover's logs pass check and @mcap/core; ` +
  `lost ${lostMessages} of ${writtenMessages} messages, ${lostBytes} bytes, at most ${Number(worstSpanNs) / 1e9} s each time`,
  crashProblems);

// ---- 3. controls

{
  const cut = Math.floor((layout[3].start + layout[3].end) / 2);
  const file = path.join(workDir, "control.mcap");
  fs.writeFileSync(file, bytes.subarray(0, cut));
  const { out } = await recoverAndCompare(file, wholeBefore(cut));
  const recovered = fs.readFileSync(out);
  const corrupted = Buffer.from(recovered);
  corrupted[Math.floor(recovered.length / 2)] ^= 0x01;
  fs.writeFileSync(out, corrupted);
  control("a flipped byte in a recovered log, @mcap/core", (await readWithMcapCore(corrupted)).problems);
  const checked = run(tidal, "log", "check", out);
  control("a flipped byte in a recovered log, tidal log check", checked.status === 1 ? [checked.stderr] : []);
  control("messages of a cut chunk expected back", (await recoverAndCompare(file, wholeBefore(layout[3].end))).problems);
}

process.exit(checks.failures === 0 ? 0 : 1);
