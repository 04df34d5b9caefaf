"""MAVLink in and out.

Reading and writing .tlog files, decoding packets to samples, encoding samples to packets.
"""
