#!/usr/bin/env bash
# MCAP files decoded by PyPI mcap + mcap-ros2-support.
exec bash services/recorder/scripts/ci_check.sh
