# The flags of the host build of the firmware's core, in one place: the Makefile includes this
# file (the C tests, `make firmware-host-lib`) and setup.py reads it (the C core that `pip
# install` builds into hoseprint/drive/sim/native/libhpcore.so). One `NAME := value` a line.
FW_CFLAGS := -std=c99 -Wall -Wextra -Werror -pedantic -g
FW_LIB_FLAGS := -O2 -fPIC -shared
