# The ThreadSanitizer canary: a deliberate data race that deploy/tsan.sh runs
# on every run and requires TSan to report, so that a green run proves TSan
# was active and that its reports (also a server child's) are found. Added by
# the top-level CMakeLists.txt in a HANDCLASP_SANITIZE=thread build only; not
# a ctest test (it fails by design).
find_package(Threads REQUIRED)
add_executable(tsan_canary_test tsan_canary_test.cc)
target_link_libraries(tsan_canary_test PRIVATE Threads::Threads)
handclasp_warnings(tsan_canary_test)
