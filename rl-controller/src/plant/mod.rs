//! The thermal plant: the simulated 16-core payload and the Linux sysfs backend (issue 3, in progress).
