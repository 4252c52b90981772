# Health of the MCAP recorder. STATE_ERROR: a write failed (a full disk, an I/O error); the recorder has
# stopped writing, its liveliness token is gone and it exits non-zero when stopped.
uint8 STATE_RECORDING=0
uint8 STATE_ERROR=1
# Wall-clock time of the report (the recorder has no robot clock).
std_msgs/Header header
uint8 state
# The file being written (the last one, after an error).
string file
# Files written so far (more than one when splitting by size or duration).
uint32 files
uint64 received
uint64 written
# Dropped because the writer's queue was full, or after a write error.
uint64 dropped
# Messages the publishers sent that never arrived: gaps in each publisher's sequence number.
uint64 lost
# Bytes in the current file.
uint64 file_bytes
# The write error, empty while recording.
string error
