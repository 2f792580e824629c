# The launcher's view of the station, published on every change.
Header header
string<=32 station
ProcessEntry[<=16] processes
