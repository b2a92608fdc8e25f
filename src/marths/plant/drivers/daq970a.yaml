# A simulated Keysight DAQ970A for pyvisa-sim: what marths' visa-daq driver says to the instrument, and what the
# instrument answers. Provenance and limits: README.md beside this file. Load it with
#   pyvisa.ResourceManager("<this file>@sim").open_resource("TCPIP0::daq970a.sim::inst0::INSTR",
#                                                          read_termination="\n", write_termination="\n")
# What it models:
#   * *IDN?, *CLS, *OPC?, SYST:ERR? (an error queue: a command it does not know, or a D/A value beyond +-12 V, is
#     refused and queued as -100,"Command error"; the real instrument gives more specific codes);
#   * the D/A outputs of a DAQM907A in each of the three slots (channels 104, 105, 204, 205, 304, 305):
#     SOUR:VOLT <v>,(@ch) sets one (fixed-point volts, -12..12), SOUR:VOLT? (@ch) reads it back;
#   * the scan configuration (CONF:VOLT:DC, VOLT:DC:NPLC, ROUT:SCAN, FORM:READ:*, TRIG:*): accepted and kept;
#   * READ? answers with the scan readings "value,channel,value,channel,..." (FORM:READ:CHAN ON).
# What it does not model: nothing is wired between the outputs and the inputs. The inputs read what the test bench
# last gave with the simulator-only command SIM:READ <the whole READ? answer> (it does not exist on the instrument);
# marths' factory starts the simulated inputs at 0 V on every scanned channel.
spec: "1.1"
devices:
  DAQ970A:
    eom:
      TCPIP INSTR:
        q: "\n"
        r: "\n"
      TCPIP SOCKET:
        q: "\n"
        r: "\n"
      USB INSTR:
        q: "\n"
        r: "\n"
      GPIB INSTR:
        q: "\n"
        r: "\n"
    error:
      error_queue:
        - q: "SYST:ERR?"
          default: '+0,"No error"'
          command_error: '-100,"Command error"'
          query_error: '-410,"Query INTERRUPTED"'
    dialogues:
      - q: "*IDN?"
        r: "Keysight Technologies,DAQ970A,SIMULATED,A.00.00-pyvisa-sim"
      - q: "*CLS"
      - q: "*OPC?"
        r: "1"
      - q: "FORM:READ:CHAN ON"
      - q: "FORM:READ:TIME OFF"
      - q: "FORM:READ:UNIT OFF"
      - q: "FORM:READ:ALAR OFF"
      - q: "TRIG:SOUR IMM"
      - q: "TRIG:COUN 1"
    properties:
      dcv_configuration:
        default: ""
        setter:
          q: "CONF:VOLT:DC {}"
      nplc:
        default: ""
        setter:
          q: "VOLT:DC:NPLC {}"
      scan_list:
        default: ""
        setter:
          q: "ROUT:SCAN {}"
      scan_readings:
        default: "+0.00000000E+00,101"
        getter:
          q: "READ?"
          r: "{}"
        setter:
          q: "SIM:READ {}"
    channels:
      dac:
        ids: [104, 105, 204, 205, 304, 305]
        can_select: True
        properties:
          volts:
            default: 0.0
            getter:
              q: "SOUR:VOLT? (@{ch_id})"
              r: "{:+.8E}"
            setter:
              q: "SOUR:VOLT {:f},(@{ch_id})"
            specs:
              type: float
              min: -12
              max: 12

resources:
  TCPIP0::daq970a.sim::inst0::INSTR:
    device: DAQ970A
