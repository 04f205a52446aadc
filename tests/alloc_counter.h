// A heap-allocation counter for tests that prove a path allocation-free.
// Linking alloc_counter.cc replaces operator new/delete and the C allocator
// (Eigen and OpenCV allocate through malloc / posix_memalign) with versions
// that count, in every thread, while g_counting is set and forward to
// glibc. Under AddressSanitizer and ThreadSanitizer nothing is replaced:
// tests then skip.
#pragma once

#include <atomic>

namespace aam::test {

extern std::atomic<bool> g_counting;
extern std::atomic<long> g_allocations;
// False when the counter is not installed (sanitizer builds).
bool AllocationCountingWorks();

}  // namespace aam::test
