# Warnings and sanitizers, applied to facecast's own targets through an interface library.
add_library(facecast_build_flags INTERFACE)
add_library(facecast::build_flags ALIAS facecast_build_flags)
target_compile_options(facecast_build_flags INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wcast-align -Wformat=2
  -Wimplicit-fallthrough $<$<BOOL:${FACECAST_WERROR}>:-Werror>)

if(FACECAST_SANITIZE)
  target_compile_options(facecast_build_flags INTERFACE
    -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined
    # GCC 12 reports false maybe-uninitialized warnings inside libstdc++ (std::regex,
    # std::function) when sanitizers are on; GCC's manual warns of such false positives.
    $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>
    # Line tables only: full debug info (-g) makes sanitized compiles about three times
    # slower (measured on session.cc, 85 s vs 27 s); ASan and UBSan reports keep file:line.
    $<$<CXX_COMPILER_ID:GNU>:-g1> $<$<CXX_COMPILER_ID:Clang>:-gline-tables-only>
    # -O1, as AddressSanitizer's documentation advises, after the build type's -O2 (the last
    # -O wins): with both sanitizers GCC 12 spends a third less time per file at -O1
    # (server/src/transport.cc, Beast websocket over SSL: 326 s -> 216 s, 3.2 -> 2.8 GB), and
    # the sanitized build is most of the CI run.
    -O1)
  target_link_options(facecast_build_flags INTERFACE -fsanitize=address,undefined)
endif()

# Applies the project's flags to a target of ours (never to generated or third-party code).
function(facecast_target_defaults target)
  target_link_libraries(${target} PRIVATE facecast::build_flags)
endfunction()
