#!/usr/bin/env bash
# The dashboard .rrd checked by `rerun rrd verify` (PyPI rerun-sdk 0.36.3).
exec bash services/dashboard/scripts/verify_rrd.sh
