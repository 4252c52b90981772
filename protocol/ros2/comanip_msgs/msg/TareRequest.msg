# Asks sensing to tare the F/T sensor: average the next samples and take them as the new bias.
std_msgs/Header header
# Number of samples to average.
uint32 samples
