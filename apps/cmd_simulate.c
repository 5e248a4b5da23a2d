/* cmd_simulate.c */
