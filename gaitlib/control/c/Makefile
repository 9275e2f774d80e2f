# The exported PHZD controller: `make` builds libphzd.a, libphzd.so and the example phzd_example (C99, libm only).
ifeq ($(origin CC),default)
CC = gcc
endif
CFLAGS ?= -O2
CFLAGS += -std=c99 -fPIC -Wall
LDLIBS = -lm
OBJ = phzd.o phzd_model.o phzd_plan_data.o

all: libphzd.a libphzd.so phzd_example

%.o: %.c phzd.h phzd_model.h
	$(CC) $(CFLAGS) -c -o $@ $<

libphzd.a: $(OBJ)
	$(AR) rcs $@ $^

libphzd.so: $(OBJ)
	$(CC) -shared -o $@ $^ $(LDLIBS)

phzd_example: main.c libphzd.a
	$(CC) $(CFLAGS) -D_POSIX_C_SOURCE=199309L -o $@ main.c libphzd.a $(LDLIBS)

clean:
	rm -f $(OBJ) libphzd.a libphzd.so phzd_example

.PHONY: all clean
