"""The layer every RFL package shares: wire conventions and QoS, the node process main,
real-time driving, run records, loop statistics, files and errors. No plant physics here.
"""
