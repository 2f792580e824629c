// Output that survives its reader. A service or a command writes its log into a pipe (a
// launcher, `tidal-spirometry … 2>&1 | head -1`, a terminal that closed). When the reader goes
// away, the next write must neither kill the process (SIGPIPE) nor throw (fmt::print fails on
// EPIPE): the process goes on with its work and writes no more to that stream.
//
//   int main(int argc, char** argv) {
//     tidal::program::survive_lost_readers();   // first, before anything is printed
//
// After that, what is written to stdout or stderr once their reader is gone is dropped. Other
// write errors (a full disk under `> file`) are still errors. Call it from main's thread
// before starting others; the rest may be called from any thread.
#pragma once

namespace tidal::program {

// Ignores SIGPIPE and makes stdout and stderr drop what their gone reader would have read.
// stdout keeps its buffering (by line on a terminal or when TIDAL_LINE_BUFFERED is set, as
// `tidal launch` does, else by block); stderr is unbuffered.
void survive_lost_readers();

// Whether stdout's reader went away: a command whose output is its result (tidal topic echo)
// stops then. False before survive_lost_readers().
bool stdout_reader_gone();

}  // namespace tidal::program
