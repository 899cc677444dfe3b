# A program outside the handclasp tree that uses the installed client
# package the way a plant integrator's would: find_package(handclasp) and
# handclasp::client, nothing else. Built by deploy/package_test.sh against
# /usr after `apt-get install ./handclasp-client_*.deb`.
cmake_minimum_required(VERSION 3.25)
project(handclasp_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(handclasp 0.1 REQUIRED)

add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE handclasp::client)
target_compile_options(consumer PRIVATE -Wall -Wextra)
