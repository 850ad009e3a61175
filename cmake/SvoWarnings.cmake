# svo_target_warnings(<target>): warnings for the project's own code only
# (third-party headers are included as SYSTEM by their imported targets).
function(svo_target_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
    -Wno-sign-conversion -Wnon-virtual-dtor -Wold-style-cast -Woverloaded-virtual)
  if(SVO_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
