#!/bin/sh
# bad_inputs.sh - the bad-input suite of tests/bad/run.sh (issue 12) as one CLI case: every case
# generated at run time, its exit status, its one-line message and nothing left behind. Its last line
# counts the cases ("bad inputs: N passed, N failed, N skipped"). Run from the repository root.
BIN=${BIN:-bin} sh tests/bad/run.sh
