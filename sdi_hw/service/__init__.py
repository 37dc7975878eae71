"""The cell as a long-running service: ``sdi service`` under systemd, driven over a socket.

Top of the stack beside ``sdi_hw.cli``: it may import drivers, executive, fakes and the core,
never the CLI (which imports it). The pieces, one job each:

- ``notify``: systemd's readiness / status / watchdog datagrams;
- ``paths``: where the control socket, the cell lock and the run records live;
- ``protocol`` and ``status``: the versioned JSON-lines protocol (``docs/service.md``);
- ``runner``: what the service needs from the cell (``CellRunner``) and the factory hook;
- ``server``: the control socket (several clients, watchers, peer credentials);
- ``lock``: one holder per cell file;
- ``daemon``: the process (lock, logging, socket, READY, watchdog, signals);
- ``client`` and ``view``: the operator commands' side (``sdi status``, ``sdi abort``, ...).
"""
