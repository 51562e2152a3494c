# The onboard example: examples/onboard/main.c with the shipped hover_nominal network.
#   make -C examples/onboard [OUT=path/to/binary] [CC=arm-none-eabi-gcc ...]
MODELS ?= ../../src/gcnet_controller/gcnet_controller/models
OUT    ?= onboard
CFLAGS ?= -std=c99 -Wall -Wextra -Werror -O2

$(OUT): main.c $(MODELS)/hover_nominal.c $(MODELS)/hover_nominal.h
	$(CC) $(CFLAGS) -I$(MODELS) -o $@ main.c $(MODELS)/hover_nominal.c -lm

.PHONY: clean
clean:
	rm -f onboard
