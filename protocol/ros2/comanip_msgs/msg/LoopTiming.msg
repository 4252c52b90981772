# Statistics of a periodic loop over the last reporting window.
float64 period_p50_us
float64 period_p99_us
float64 period_max_us
# Ticks that started later than the period tolerance allows.
uint64 overruns
float64 compute_p50_us
float64 compute_p99_us
