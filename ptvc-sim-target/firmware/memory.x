/* QEMU's mps2-an386 (Cortex-M4F): ZBT SSRAM1 at 0 holds the code as flash would, SSRAM2/3 at
   0x20000000 is the RAM. The trajectory table is flashed on its own at TABLE (QEMU:
   `-device loader,file=<table>,addr=0x00200000,force-raw=on`), as a firmware keeps its data in
   a flash sector apart from its code; a chain build's robot model likewise at MODEL
   (`addr=0x00300000`). RAM is given 256 KiB here (a chain of 7 joints in f64 needs more than 64); what the firmware uses of it (.data + .bss +
   the painted stack depth) is what BENCHMARKS.md reports. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 2M
  TABLE : ORIGIN = 0x00200000, LENGTH = 1M
  MODEL : ORIGIN = 0x00300000, LENGTH = 64K
  RAM   : ORIGIN = 0x20000000, LENGTH = 256K
}

_table_start = ORIGIN(TABLE);
_table_size = LENGTH(TABLE);
_model_start = ORIGIN(MODEL);
_model_size = LENGTH(MODEL);
