# Benchmarks: built with the project, run by tests/bench/run.sh, never by CTest.
add_executable(treeray_bench bench_main.cc model_load.cc raw_frame.cc)
target_link_libraries(treeray_bench PRIVATE treeray_coordinator treeray_warnings)
